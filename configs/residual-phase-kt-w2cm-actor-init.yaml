# SAC variant residual-phase-kt-w2cm-actor-init (docs/results/sac-variants.md): residual-phase-kt-w2cm with the
# actor starting at a = 0 (the synergy) and σ = e^−1.5.
algo: sac
kt_scale: 0.01
actor_init_log_std: -1.5
task:
  action_mode: residual
  observe_phase: true
  reward:
    w2: 100.0
