# The two-attempt Eq. 9 recipe of the 3 rad/s scene (episode-rlpd-centred-eq9-retry-js3.yaml) in a scene whose
# fingers also grip harder: finger friction 1.2 instead of the paper's 0.8 (scene.gripper.lateral_friction; the
# setting that made the best fixed grasp both more successful and less chaotic, docs/results/grasp-ceiling.md,
# "Which scene settings make a grasp less chaotic"). Everything else is that recipe's, its centre included. The
# prior data are the train split's retry grid recorded in this scene (multifinger ceiling --grid retry --split
# train --repeats 1 --set scene.gripper.joint_speed_radps=3.0 --set scene.gripper.lateral_friction=1.2).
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
    centre_close_time_s: 2.0
    centre_commands_rad: [0.4, 0.2, 0.4, 0.2]
