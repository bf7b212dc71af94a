"""`expert`: the simulator's planner over the true state, emitted as the JSON a VLM would write."""

from __future__ import annotations

from agent_runtime.errors import ConfigError
from agent_runtime.plan_text import plan_text
from agent_runtime.policies.base import Generation, GenerationRequest, require_context


class ExpertPolicy:
    name = "expert"

    async def generate(self, request: GenerationRequest) -> Generation:
        ctx = require_context(request, self.name)
        if ctx.expert is None:
            raise ConfigError("the expert policy needs an environment with an expert_plan() method")
        ids = ctx.expert()
        last = ctx.history[-1] if ctx.history else None
        reasoning = (
            "No action has been taken yet; plan from the initial state."
            if last is None
            else f"The last action returned: {last.feedback} Replanning from the current state."
        )
        text = plan_text(ids, ctx.actions, language_only=ctx.language_only, reasoning=reasoning)
        return Generation(text=text)

    async def aclose(self) -> None:
        return None
