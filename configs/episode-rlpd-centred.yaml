# Learned grasp parameters around the best fixed grasp of the train objects (docs/results/learned-grasp-parameters.md):
# the recipe of episode-rlpd.yaml with the per-episode action map centred (a = 0) on the best fixed variant of
# the grasp ceiling on the 100 train objects — the two fingers on the grasp's closing axis at F = 0.4, the
# other two at 0.2, a 2 s close (F0.4-0.2_2s_axis, 45 % there; the synergy 26 %) — instead of on the synergy.
# The policy starts at that grasp and learns per-object corrections: each finger ±0.2 rad (clipped to the
# command range), the closing time ×/÷ 2, the palm ±3 cm, the yaw ±45°. The prior data are re-expressed in
# this map (the same grasps); every grid variant lies inside it. They are the committed records of
#   multifinger ceiling --split train --repeats 1 --workers 2 --out runs/ceiling-train
algo: sac
total_steps: 400
train_mode: place
learning_starts: 0
gradient_steps: 20
batch_size: 256
hidden: [256, 256]
num_critics: 10
prior_data: results/grasp-ceiling/train-split
checkpoint_every: 50
task:
  action_mode: episode
  observation: full
  success_bonus: 1.0
  reward:
    w1: 0.0
    w3: 0.0
  episode_action:
    centre_close_time_s: 2.0
    centre_commands_rad: [0.4, 0.2, 0.4, 0.2]
