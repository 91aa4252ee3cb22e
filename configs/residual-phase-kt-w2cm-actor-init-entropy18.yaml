# SAC variant residual-phase-kt-w2cm-actor-init-entropy18 (docs/results/sac-variants.md):
# residual-phase-kt-w2cm-actor-init with SAC's target entropy −18 instead of −6.
algo: sac
kt_scale: 0.01
actor_init_log_std: -1.5
target_entropy: -18.0
task:
  action_mode: residual
  observe_phase: true
  reward:
    w2: 100.0
