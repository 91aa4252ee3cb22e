# SAC variant residual-latch-kt (docs/results/sac-variants.md): residual actions on the synergy (h and φ
# latched once the fingers close), κ and τ in 1/cm inside the networks.
algo: sac
kt_scale: 0.01
task:
  action_mode: residual
