# SAC variant place-mode-bonus200-absolute (docs/results/sac-variants.md): Eq. 8 actions, κ and τ in 1/cm
# inside the networks, training episodes that end with the scripted carry and a reward of 200 for a place.
algo: sac
kt_scale: 0.01
train_mode: place
task:
  success_bonus: 200.0
