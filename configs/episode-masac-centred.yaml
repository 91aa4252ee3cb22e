# The centred single-agent recipe (episode-rlpd-centred.yaml) for the team (docs/multiagent.md): the wrist agent
# chooses the yaw offset, the palm height and the closing time, each finger agent its own closing command, all once
# per episode around the train split's best fixed grasp; MASAC with critics on S and the joint action, one actor
# and critic shared by the fingers, each finger seeing the shared block plus its own κ and τ. The prior data are
# the same recorded episodes split into per-agent actions. The critics are twins (TorchRL's REDQ ensemble cannot
# serve central critics). Variants: configs/episode-isac-centred.yaml; --set share_fingers=false,
# full_observation=true; with Eq. 9's reward (task.success_bonus=0, task.reward.w1=5, task.reward.w3=20) also
# rewards=decomposed.
algo: masac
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
