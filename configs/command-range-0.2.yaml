# SAC variant command-range-0.2 (docs/results/sac-variants.md): the paper's finger command range ± 0.2 rad
# instead of ± 0.4 rad.
algo: sac
task:
  scene:
    gripper:
      command_min_rad: -0.2
      command_max_rad: 0.2
