# SAC variant kt-cm-w2-dm-phi-residual (docs/results/sac-variants.md): kt-cm-w2-dm with φ as a residual of
# ± 0.15 rad around the best grasp's wrist yaw.
algo: sac
kt_scale: 0.01
task:
  phi_residual_rad: 0.15
  reward:
    w2: 10.0
