# MASAC (docs/multiagent.md) with an actor and a critic of its own for each finger.
# Results: docs/results/multiagent-ablation.md (variant masac_unshared).
algo: masac
share_fingers: false
