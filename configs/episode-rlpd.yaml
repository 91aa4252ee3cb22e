# Learned grasp parameters (docs/results/learned-grasp-parameters.md): one decision per episode — the
# synergy's yaw, palm height, closing time and a closing command per finger (task.action_mode: episode,
# a = 0 is the synergy) — from the full observation (Eq. 7 plus the wrist height, each grasp's z and the
# phase). Reward: success of the protocol's place (Eq. 9's weights at 0, success_bonus 1). SAC in the way
# of RLPD (Ball et al. 2023): half of every batch from prior data, a LayerNorm critic ensemble of 10 with
# REDQ's target over a random pair, 20 updates per env step, 256-wide networks. Prior data: the grasp
# ceiling's episodes on the train objects, the committed records of
#   multifinger ceiling --split train --repeats 1 --workers 2 --out runs/ceiling-train
# Budget: 400 training episodes, the paper's (2x10^4 steps of 50-step episodes).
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
