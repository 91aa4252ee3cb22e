# ISAC (docs/multiagent.md): independent learners, each agent's critics on its own observation and action,
# one actor and critic shared by the fingers; every other setting the paper's (the defaults).
# Results: docs/results/multiagent-ablation.md (variant isac_shared).
algo: isac
