# SAC variant kt-cm-w2-dm (docs/results/sac-variants.md): κ and τ in 1/cm inside the networks, d of Eq. 9 in dm.
algo: sac
kt_scale: 0.01
task:
  reward:
    w2: 10.0
