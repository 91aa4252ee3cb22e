# The two-attempt recipe at 3 rad/s (episode-rlpd-centred-eq9-retry-js3.yaml) with its second decision told how
# the first attempt ended: observation "feedback" (privileged: it reads the object's pose) = "full" plus the
# first attempt's action, the object's height above its rest height and the fingertips' mean distance from the
# object's centre after that attempt's lift (zeros at the first decision). Everything else is that recipe's; its
# prior data (the train split's retry grid, recorded in the "full" layout) get these slots from their records.
# A privileged recipe: it measures what knowing why the first attempt failed is worth, not a deployable policy.
algo: sac
total_steps: 400
train_mode: place
learning_starts: 0
gradient_steps: 20
batch_size: 256
hidden: [256, 256]
num_critics: 10
prior_data: results/grasp-ceiling/train-retry-js3
checkpoint_every: 50
task:
  action_mode: episode
  observation: feedback
  success_bonus: 0.0
  reward:
    w1: 5.0
    w3: 20.0
  scene:
    gripper:
      joint_speed_radps: 3.0
  episode_action:
    attempts: 2
    centre_close_time_s: 2.0
    centre_commands_rad: [0.4, 0.2, 0.4, 0.2]
