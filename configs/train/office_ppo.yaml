# Default PPO run on office (fields of cosearch.agents.ppo.TrainConfig; flags override).
scenario: office
algo: maskable_ppo
total_timesteps: 300000
seed: 0
n_copies: 4
map_view: 2d
action_encoding: discrete
reward: anytime
n_steps: 128
batch_size: 256
n_epochs: 4
learning_rate: 0.0003
gamma: 0.99
gae_lambda: 0.95
clip_range: 0.2
ent_coef: 0.01
features_dim: 128
cnn_channels: [16, 32]
checkpoint_every: 50000
run_dir: runs
threads: 1
