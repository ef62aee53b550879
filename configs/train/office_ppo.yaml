# Default PPO run on office (fields of cosearch.agents.ppo.TrainConfig; flags override).
scenario: office
algo: maskable_ppo
total_timesteps: 900000         # ~21 min here (718 agent-steps/s)
seed: 0
n_copies: 8
map_view: 2d
action_encoding: discrete
reward: anytime
n_steps: 64
batch_size: 256
n_epochs: 4
learning_rate: 0.0005
gamma: 0.995
gae_lambda: 0.95
clip_range: 0.2
ent_coef: 0.02
features_dim: 64
cnn_channels: [8, 16]
checkpoint_every: 50000
run_dir: runs
threads: 1
