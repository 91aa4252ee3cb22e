# ISAC (docs/multiagent.md) with an actor and a critic of its own for each finger.
# Results: docs/results/multiagent-ablation.md (variant isac_unshared).
algo: isac
share_fingers: false
