# The default PPO run on office: every field of TrainConfig (agents/train_config.py, the one
# place the defaults are written; `python train.py --help` lists them) at its default.
# Action scoring: the policy scores every action from its action_features row (the env
# option) with weights set by a CNN over the maps. object_search_v1: one SB3 slot per env
# copy holds the agent due to decide. A config file sets only what differs from the
# defaults (office_procgen_ppo.yaml); flags override both.
{}
