# SAC variant step-0.2s-kt-cm-w2-dm (docs/results/sac-variants.md): 0.2 s per action, κ and τ in 1/cm inside
# the networks, d of Eq. 9 in dm.
algo: sac
kt_scale: 0.01
task:
  action_duration_s: 0.2
  reward:
    w2: 10.0
