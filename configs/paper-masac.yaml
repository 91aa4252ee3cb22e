# MASAC (docs/multiagent.md): the wrist and four finger agents, critics on S and the joint action, one actor
# and critic shared by the fingers; every other setting the paper's (the defaults).
# Results: docs/results/multiagent-ablation.md (variant masac_shared).
algo: masac
