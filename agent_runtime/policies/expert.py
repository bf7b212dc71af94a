"""`expert`: the simulator's planner over the true state, emitted as the JSON a VLM would write."""

from __future__ import annotations

from agent_runtime.errors import ConfigError
from agent_runtime.plan_text import plan_text
from agent_runtime.policies.base import (
    Generation,
    GenerationRequest,
    PolicyContext,
    require_context,
)


class ExpertPolicy:
    name = "expert"

    async def generate(self, request: GenerationRequest) -> Generation:
        ctx = require_context(request, self.name)
        if ctx.vab_env is not None:
            return Generation(text=_vab_reply(ctx))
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


def _vab_reply(ctx: PolicyContext) -> str:
    from agent_runtime.vab.scripted import first_sentence, reply_text

    if ctx.expert_action is None:
        raise ConfigError("the expert policy needs an environment with an expert_action() method")
    action = ctx.expert_action()
    last = ctx.history[-1] if ctx.history else None
    thought = (
        "Start from the task goal and take the first step of the plan."
        if last is None
        else f"The last feedback was: {last.feedback} Continue from the current state."
    )
    return reply_text(action, first_sentence(ctx.observation_text), thought)
