# The paper's SAC (paper-sac.yaml: every learning setting at the paper's and SB2's values), run the fast way:
# TorchRL's twin-Q loss computed on a batched critic ensemble (loss: fused — the same loss, docs/learning.md)
# and two env worker processes stepping episodes side by side while the training process learns
# (env_workers: 2). The episodes drawn differ from paper-sac.yaml's (worker k > 0 draws from its own seed),
# so its runs are other samples of the same algorithm. Results: docs/results/paper-reproduction.md
# (python scripts/reproduce_paper.py --config paper-sac-fast --train-jobs 1 trains and evaluates seeds 0, 1, 2).
algo: sac
loss: fused
env_workers: 2
