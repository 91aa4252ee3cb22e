# The best single-agent recipe (episode-rlpd-centred-eq9.yaml) with a second grasp attempt: an attempt that
# leaves the object below the freeze height (5 cm) is followed by letting go, the wrist back to the capture
# pose, a new image and plan, and a second decision (task.episode_action.attempts; docs/learning.md, "Action
# maps"). The prior data are the train-split ceiling's grid with two attempts (multifinger ceiling --grid retry
# --split train --repeats 1), recorded with the same number of attempts. Eq. 9 is paid once per episode, on
# its last decision (an attempt that another follows pays 0). total_steps counts decisions, so no
# run sees more than 400 training episodes (the paper's 2x10^4 steps of 50).
algo: sac
total_steps: 400
train_mode: place
learning_starts: 0
gradient_steps: 20
batch_size: 256
hidden: [256, 256]
num_critics: 10
prior_data: results/grasp-ceiling/train-retry
checkpoint_every: 50
task:
  action_mode: episode
  observation: full
  success_bonus: 0.0
  reward:
    w1: 5.0
    w3: 20.0
  episode_action:
    attempts: 2
    centre_close_time_s: 2.0
    centre_commands_rad: [0.4, 0.2, 0.4, 0.2]
