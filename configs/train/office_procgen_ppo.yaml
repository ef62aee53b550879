# PPO on the 64 train layouts of office_procgen, held-out test layouts for evaluation
# (fields of cosearch.agents.ppo.TrainConfig; flags override). Action scoring, as in
# office_ppo.yaml: every action is scored from its action_features row with weights set by a
# CNN over the maps.
scenario: office_procgen
env_version: v1
algo: maskable_ppo
total_timesteps: 100000
seed: 0
n_copies: 8
map_view: 2d
action_encoding: discrete
reward: expected
action_features: true
n_steps: 256
batch_size: 512
n_epochs: 4
learning_rate: 0.0005
gamma: 0.995
gae_lambda: 0.95
clip_range: 0.2
ent_coef: 0.01
features_dim: 64
cnn_channels: [8, 16]
checkpoint_every: 50000
run_dir: runs
threads: 1
