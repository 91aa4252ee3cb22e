# SAC variant residual-phase-kt-w2cm (docs/results/sac-variants.md): residual-phase-kt with d of Eq. 9 in cm.
algo: sac
kt_scale: 0.01
task:
  action_mode: residual
  observe_phase: true
  reward:
    w2: 100.0
