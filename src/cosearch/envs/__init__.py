"""PettingZoo environments over the cosearch domain model.

Importing this package registers ``cosearch/ObjectSearch-v1`` (the asynchronous team, the
default) and ``cosearch/ObjectSearch-v0`` (lockstep legacy) with PettingZoo's registry:
``pettingzoo.make("parallel", "cosearch/ObjectSearch-v1", scenario="tiny")``. The registry
came with pettingzoo 1.27; on older releases (1.24 to 1.26) the envs work the same and are
simply not registered.
"""

try:
    from pettingzoo import aec_registry, parallel_registry, register
except ImportError:  # pettingzoo < 1.27 has no registry
    aec_registry = parallel_registry = register = None

ENV_ID = "cosearch/ObjectSearch-v1"
ENV_IDS = {"v0": "cosearch/ObjectSearch-v0", "v1": ENV_ID}
ENV_VERSIONS = ("v1", "v0")

if register is not None:
    for _version, _id in ENV_IDS.items():
        _module = f"cosearch.envs.object_search_{_version}"
        if _id not in parallel_registry:
            register("parallel", _id, entry_point=f"{_module}:parallel_env")
        if _id not in aec_registry:
            register("aec", _id, entry_point=f"{_module}:env")


def env_module(version: str):
    """The module ``object_search_<version>`` (``parallel_env``, ``env``, ``raw_env``)."""
    if version not in ENV_VERSIONS:
        raise ValueError(f"env version must be one of {list(ENV_VERSIONS)}, got {version!r}")
    import importlib

    return importlib.import_module(f"cosearch.envs.object_search_{version}")


def native_env(version: str):
    """The plain ParallelEnv class of ``object_search_<version>``: the env's own Dict
    observations, and finished agents leave ``agents`` (the PettingZoo convention). The
    package's own evaluation, training and tuning step it; ``parallel_env`` wraps it where
    its defaults differ (v1: ``finished="wait"``)."""
    module = env_module(version)
    return module.ObjectSearchV1Env if version == "v1" else module.ObjectSearchEnv


__all__ = ["ENV_ID", "ENV_IDS", "ENV_VERSIONS", "env_module", "native_env"]
