# Behaviour cloning of the centralised planner by the residual network (rate_prior 10), not
# PPO training: python benchmarks/imitation.py --decisions 20000 --held_out 1000 --data
# runs/bc_planner_20k.npz --seed 2 --run_name bc_planner_s2 (docs/results.md, imitation);
# seed 2 of five by J on the train layouts. total_timesteps is the dataset's size.
scenario: office_procgen
override: ''
randomize: ''
env_version: v1
algo: maskable_ppo
total_timesteps: 20000
seed: 2
n_copies: 8
workers: 1
map_view: 2d
action_encoding: discrete
reward: expected
fusion: ''
n_steps: 256
batch_size: 512
n_epochs: 4
learning_rate: 0.0005
anneal_lr: false
gamma: 0.995
gae_lambda: 0.95
clip_range: 0.2
ent_coef: 0.01
features_dim: 64
cnn_channels:
- 8
- 16
action_features: true
inputs: all
rate_prior: 10.0
any_size: false
checkpoint_every: 50000
run_dir: runs
run_name: bc_planner_s2
threads: 1
resume: ''
