"""`random`: uniformly drawn valid actions (1-5 per plan), seeded per episode and call."""

from __future__ import annotations

from agent_runtime.plan_text import plan_text
from agent_runtime.policies.base import Generation, GenerationRequest, require_context


class RandomPolicy:
    name = "random"

    def __init__(self, max_plan: int = 5) -> None:
        self.max_plan = max_plan

    async def generate(self, request: GenerationRequest) -> Generation:
        ctx = require_context(request, self.name)
        rng = ctx.rng("random")
        if ctx.vab_env is not None:
            from agent_runtime.vab.scripted import random_call, reply_text

            call = random_call(ctx.vab_env, ctx.known, rng)
            return Generation(text=reply_text(call, "random", "random call"))
        ids = [rng.randrange(len(ctx.actions)) for _ in range(rng.randint(1, self.max_plan))]
        text = plan_text(ids, ctx.actions, language_only=ctx.language_only, reasoning="random plan")
        return Generation(text=text)

    async def aclose(self) -> None:
        return None
