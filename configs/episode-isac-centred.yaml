# ISAC on the team recipe of episode-masac-centred.yaml (every setting the same, docs/multiagent.md): independent
# learners, each agent's twin critics on its own observation and action only, the fingers sharing one actor and
# critic. Variants: --set share_fingers=false, full_observation=true.
algo: isac
total_steps: 400
train_mode: place
learning_starts: 0
gradient_steps: 20
batch_size: 256
hidden: [256, 256]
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
