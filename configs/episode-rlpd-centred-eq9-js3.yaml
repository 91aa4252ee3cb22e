# The Eq. 9 recipe (episode-rlpd-centred-eq9.yaml) in the scene with faster finger servos: a 3 rad/s speed
# clamp on every finger joint instead of 1 rad/s (docs/results/servo-speed.md: the clamp, not the torque limit,
# sets how well a closed hand holds). Everything else is that recipe's, its centre included (F = 0.4 on the
# closing axis, 0.2 across, a 2 s close: 60 % on the train episodes in this scene, 1 point below their best
# fixed grasp); the prior data are the train split's grasp ceiling recorded in this scene (prior data from
# another scene are refused).
algo: sac
total_steps: 400
train_mode: place
learning_starts: 0
gradient_steps: 20
batch_size: 256
hidden: [256, 256]
num_critics: 10
prior_data: results/grasp-ceiling/train-js3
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
  episode_action:
    centre_close_time_s: 2.0
    centre_commands_rad: [0.4, 0.2, 0.4, 0.2]
