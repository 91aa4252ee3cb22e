# The centred recipe (episode-rlpd-centred.yaml) with the reward of Eq. 9 as the paper writes it — the fingers'
# distance term (w1 = 5), the lift term (w3 = 20) — and no success term, instead of the success of the place.
# On the uncentred recipe this reward gave 39.4 % against the success reward's 36.0 % (seed 0,
# docs/results/learned-grasp-parameters.md, ablation); this recipe asks whether it adds to the centring.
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
  success_bonus: 0.0
  reward:
    w1: 5.0
    w3: 20.0
  episode_action:
    centre_close_time_s: 2.0
    centre_commands_rad: [0.4, 0.2, 0.4, 0.2]
