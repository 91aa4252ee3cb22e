# SAC variant residual-latch-kt-w2cm (docs/results/sac-variants.md): residual-latch-kt with d of Eq. 9 in cm.
algo: sac
kt_scale: 0.01
task:
  action_mode: residual
  reward:
    w2: 100.0
