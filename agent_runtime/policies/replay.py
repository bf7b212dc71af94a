"""`replay:FILE`: replays recorded action names; FILE is JSON `{episode_id: [action names]}`
(for VisualAgentBench envs: `{episode_id: [call strings]}`, one per turn).

Each call emits the not-yet-executed remainder (the history says how many ran), so every
recorded action is executed in order even when one fails; then an empty plan ends the episode.
"""

from __future__ import annotations

import json
from pathlib import Path

from agent_runtime.errors import ConfigError
from agent_runtime.plan_text import plan_text
from agent_runtime.policies.base import Generation, GenerationRequest, require_context


class ReplayPolicy:
    name = "replay"

    def __init__(self, path: str | Path) -> None:
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ConfigError(f"cannot read replay file {path}: {exc}") from exc
        if not isinstance(data, dict) or not all(
            isinstance(v, list) and all(isinstance(x, str) for x in v) for v in data.values()
        ):
            raise ConfigError(
                f"replay file {path} must be a JSON object {{episode_id: [action names]}}"
            )
        self.trajectories: dict[str, list[str]] = data

    async def generate(self, request: GenerationRequest) -> Generation:
        ctx = require_context(request, self.name)
        names = self.trajectories.get(ctx.episode_id, [])
        remaining = names[len(ctx.history) :]
        if ctx.vab_env is not None:
            return Generation(text=_vab_next(ctx.vab_env, remaining))
        ids = []
        for name in remaining:
            action_id = ctx.actions.id_of(name)
            if action_id is None:
                raise ConfigError(
                    f"replay action {name!r} of {ctx.episode_id} is not in the action list"
                )
            ids.append(action_id)
        text = plan_text(ids, ctx.actions, language_only=ctx.language_only, reasoning="replay")
        return Generation(text=text)

    async def aclose(self) -> None:
        return None


def _vab_next(env: str, remaining: list[str]) -> str:
    """VAB replays one recorded call per turn; past the end it ends the episode the harness's
    way (`done()` in OmniGibson, an `execute` with `terminate` in Minecraft)."""
    from agent_runtime.vab.scripted import reply_text

    if remaining:
        return reply_text(remaining[0], "replay", "replay")
    end = "done()" if env == "omnigibson" else 'execute("terminate")'
    return reply_text(end, "replay", "the recorded trajectory is over")
