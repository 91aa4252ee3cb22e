# The two-attempt Eq. 9 recipe (episode-rlpd-centred-eq9-retry.yaml) in the scene with 3 rad/s finger servos
# (episode-rlpd-centred-eq9-js3.yaml; docs/results/servo-speed.md). Everything else is the two-attempt
# recipe's: a second decision on a new image and plan after an attempt that leaves the object below 5 cm,
# Eq. 9 paid once per episode on its last decision, at most 400 training episodes. The prior data are the
# train split's retry grid recorded in this scene (multifinger ceiling --grid retry --split train --repeats 1
# --set scene.gripper.joint_speed_radps=3.0); prior data from another scene are refused.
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
  observation: full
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
