# SAC variant residual-nolatch (docs/results/sac-variants.md): residual actions on the synergy, h and φ
# free at every step (not latched once the fingers close).
algo: sac
task:
  action_mode: residual
  residual:
    latch_pose: false
