# SAC variant step-0.2s (docs/results/sac-variants.md): each action held 0.2 s instead of 0.1 s.
algo: sac
task:
  action_duration_s: 0.2
