# PPO on the 64 train layouts of office_procgen, held-out test layouts for evaluation: the
# default run (TrainConfig's defaults, as office_ppo.yaml) on the layout family, shorter.
scenario: office_procgen
total_timesteps: 100000
