# SAC variant residual-phase-kt (docs/results/sac-variants.md): residual actions, the episode phase t / 50
# in the observation, κ and τ in 1/cm inside the networks.
algo: sac
kt_scale: 0.01
task:
  action_mode: residual
  observe_phase: true
