# SAC variant residual-nolatch-kt (docs/results/sac-variants.md): residual-nolatch with κ and τ in 1/cm
# inside the networks.
algo: sac
kt_scale: 0.01
task:
  action_mode: residual
  residual:
    latch_pose: false
