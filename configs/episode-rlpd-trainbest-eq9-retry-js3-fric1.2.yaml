# The two-attempt Eq. 9 recipe of the finger-friction scene (episode-rlpd-centred-eq9-retry-js3-fric1.2.yaml)
# centred on that scene's best fixed grasp of the train split instead of the 3 rad/s scene's: a = 0 closes every
# finger with F = 0.4 in the synergy's time (variant F0.4, the "best_fixed" of
# results/grasp-ceiling/train-retry-js3-fric1.2/summary.json, 74 % of the train episodes; the previous centre
# F0.4-0.2_2s_axis: 73 %). The centre is chosen from train objects only. F = 0.4 is the command's upper bound, so
# the finger actions reach 0.4 ± 0.2 clipped to [0.2, 0.4]. Everything else is the parent recipe's.
algo: sac
total_steps: 400
train_mode: place
learning_starts: 0
gradient_steps: 20
batch_size: 256
hidden: [256, 256]
num_critics: 10
prior_data: results/grasp-ceiling/train-retry-js3-fric1.2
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
    centre_commands_rad: [0.4, 0.4, 0.4, 0.4]
