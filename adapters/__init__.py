"""Benchmark adapters: gymnasium environments, one sub-package per benchmark.

Each sub-package's `__init__` declares its envs (`ENVS`, a tuple of `agent_runtime.envinfo.
EnvInfo`) and imports nothing heavy. Importing this package gathers them and registers every id
with gymnasium (`gymnasium.make("EB-Habitat-v0")` then works); no simulator is imported until an
env is made.
"""

from __future__ import annotations

import importlib
import pkgutil

from agent_runtime.envinfo import EnvInfo


def _gather() -> tuple[EnvInfo, ...]:
    found: list[EnvInfo] = []
    for sub in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if sub.ispkg:
            found.extend(getattr(importlib.import_module(f"{__name__}.{sub.name}"), "ENVS", ()))
    return tuple(found)


ENVS = _gather()
for _info in ENVS:
    _info.register()

REGISTERED_IDS = tuple(info.env_id for info in ENVS)
