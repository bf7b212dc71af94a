"""Benchmark adapters: gymnasium environments registered by string id.

Importing this package registers the ids; no simulator is imported until an env is made.
"""

from __future__ import annotations

import gymnasium

_ENVS = {
    "EB-Habitat-v0": "adapters.eb_habitat.env:HabitatEnv",
    "EB-Habitat-Real-v0": "adapters.eb_habitat.real:RealHabitatEnv",
    "EB-Alfred-v0": "adapters.eb_alfred.env:AlfredEnv",
    "EB-Alfred-Real-v0": "adapters.eb_alfred.real:RealAlfredEnv",
}

for _env_id, _entry in _ENVS.items():
    if _env_id not in gymnasium.registry:
        # The env enforces EmbodiedBench's 30-step / 10-invalid limits itself.
        gymnasium.register(id=_env_id, entry_point=_entry, disable_env_checker=True)

REGISTERED_IDS = tuple(_ENVS)
