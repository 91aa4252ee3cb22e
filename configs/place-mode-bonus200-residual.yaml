# SAC variant place-mode-bonus200-residual (docs/results/sac-variants.md): residual actions, the episode phase
# in the observation, κ and τ in 1/cm inside the networks, the actor starting at a = 0 with σ = e^−1.5, and
# training episodes that end with the scripted carry and a reward of 200 for a place. The page's -60k row is
# this file with --steps 60000, resuming a copy of its 2×10^4-step run (scripts/screen_sac_variants.sh).
algo: sac
kt_scale: 0.01
actor_init_log_std: -1.5
train_mode: place
task:
  action_mode: residual
  observe_phase: true
  success_bonus: 200.0
