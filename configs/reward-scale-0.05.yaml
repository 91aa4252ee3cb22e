# SAC variant reward-scale-0.05 (docs/results/sac-variants.md): Eq. 9 rewards × 0.05 before learning
# (≈ 20 per step → ≈ 1).
algo: sac
reward_scale: 0.05
