# The two-attempt Eq. 9 recipe of the finger-friction scene (episode-rlpd-centred-eq9-retry-js3-fric1.2.yaml)
# without prior data: every batch is sampled from the run's own 400 training decisions (on train objects), as in
# plain SAC; the centre (a = 0 closes with F0.4-0.2_2s_axis in 2 s), the critic ensemble, the update-to-data ratio
# of 20 and the full observation stay. Its seed 0 is the "no prior data" row of the recipe's ablation
# (scripts/ablate_learned.py --recipe episode-rlpd-centred-eq9-retry-js3-fric1.2, docs/results/finger-friction.md).
algo: sac
total_steps: 400
train_mode: place
learning_starts: 0
gradient_steps: 20
batch_size: 256
hidden: [256, 256]
num_critics: 10
prior_data: null
checkpoint_every: 50
task:
  action_mode: episode
  observation: full
  success_bonus: 0.0
  reward:
    w1: 5.0
    w3: 20.0
  scene:
    gripper:
      joint_speed_radps: 3.0
      lateral_friction: 1.2
  episode_action:
    attempts: 2
    centre_close_time_s: 2.0
    centre_commands_rad: [0.4, 0.2, 0.4, 0.2]
