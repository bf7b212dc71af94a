"""A scripted model: returns queued texts and records every request it saw."""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence

from agent_runtime.policies.base import Generation, GenerationRequest


def plan_json(*ids: int, names: Sequence[str] | None = None) -> str:
    items = [{"action_id": i, "action_name": names[k] if names else "x"} for k, i in enumerate(ids)]
    return json.dumps(
        {"reasoning_and_reflection": "", "language_plan": "", "executable_plan": items}
    )


class ScriptedPolicy:
    name = "scripted"

    def __init__(self, outputs: Sequence[str] | Callable[[GenerationRequest], str]) -> None:
        self._outputs = outputs
        self.requests: list[GenerationRequest] = []

    async def generate(self, request: GenerationRequest) -> Generation:
        self.requests.append(request)
        if callable(self._outputs):
            return Generation(self._outputs(request))
        k = min(len(self.requests) - 1, len(self._outputs) - 1)
        return Generation(self._outputs[k])

    async def aclose(self) -> None:
        return None

    def prompt_texts(self) -> list[str]:
        return [r.messages[-1]["content"][-1]["text"] for r in self.requests]
