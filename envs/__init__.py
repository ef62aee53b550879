"""PettingZoo environments over the cosearch domain model.

Importing this package registers ``cosearch/ObjectSearch-v0`` with PettingZoo's registry:
``pettingzoo.make("parallel", "cosearch/ObjectSearch-v0", scenario="tiny")``.
"""

from pettingzoo import aec_registry, parallel_registry, register

ENV_ID = "cosearch/ObjectSearch-v0"

if ENV_ID not in parallel_registry:
    register("parallel", ENV_ID, entry_point="cosearch.envs.object_search_v0:parallel_env")
if ENV_ID not in aec_registry:
    register("aec", ENV_ID, entry_point="cosearch.envs.object_search_v0:env")

__all__ = ["ENV_ID"]
