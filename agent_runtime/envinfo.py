"""What the runtime knows of an env before making it: its gymnasium id and entry point, prompt
family, splits and episode counts, the plan format it speaks, the short names `--env` takes.

Each adapter package declares its envs as a tuple `ENVS` of these in its `__init__`, which
imports nothing heavy; `agent_runtime.envs` collects them on first use.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium

from agent_runtime.formats.names import JSON_PLAN


@dataclass(frozen=True)
class EnvInfo:
    env_id: str
    # Imported before the env is made (it may register the id with gymnasium itself).
    module: str
    prompt_family: str
    splits: tuple[str, ...]
    episodes_per_split: int
    # The plan format the env speaks: a key of the format registry (agent_runtime.formats).
    format: str = JSON_PLAN
    # "module:Class" registered with gymnasium under `env_id` when the env is first made.
    entry_point: str = ""
    aliases: tuple[str, ...] = ()

    def register(self) -> None:
        """Register `entry_point` with gymnasium under `env_id`, once."""
        if self.entry_point and self.env_id not in gymnasium.registry:
            # Each env enforces its benchmark's limits (EB: 30 steps / 10 invalid; VAB: rounds).
            gymnasium.register(id=self.env_id, entry_point=self.entry_point,
                               disable_env_checker=True)  # fmt: skip
