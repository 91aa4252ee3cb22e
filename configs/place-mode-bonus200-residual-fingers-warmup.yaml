# SAC variant place-mode-bonus200-residual-fingers-warmup (docs/results/sac-variants.md):
# place-mode-bonus200-residual with the fingers as the only residuals (h and φ are the synergy's) and the
# critics learning alone for the first 5,000 steps. The page's -60k row is this file with --steps 60000,
# resuming a copy of its 2×10^4-step run (scripts/screen_sac_variants.sh).
algo: sac
kt_scale: 0.01
actor_init_log_std: -1.5
actor_warmup_steps: 5000
train_mode: place
task:
  action_mode: residual
  observe_phase: true
  success_bonus: 200.0
  residual:
    h_range_m: 0.0
    phi_range_rad: 0.0
