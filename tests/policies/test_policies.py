from __future__ import annotations

import asyncio
import json
import random

import pytest

from agent_runtime.actions import ActionSpace
from agent_runtime.errors import ConfigError, UnknownPolicy
from agent_runtime.formats.eb.inject import candidates
from agent_runtime.formats.eb.parsing import parse_plan
from agent_runtime.policies import make_policy
from agent_runtime.policies.base import Generation, GenerationRequest, PolicyContext
from agent_runtime.policies.inject import InjectPolicy


def ctx(actions, history=(), step=0, expert=None, seed=0):
    return PolicyContext("base/0", "instr", actions, tuple(history), step, True, expert, seed)


def test_registry_errors():
    with pytest.raises(UnknownPolicy, match="Registered"):
        make_policy("nope")
    with pytest.raises(UnknownPolicy):
        make_policy("replay")  # needs a file
    with pytest.raises(ConfigError):
        make_policy("replay:/does/not/exist.json")


def test_random_policy_is_seeded_and_valid(habitat_actions):
    policy = make_policy("random")
    a = asyncio.run(policy.generate(GenerationRequest([], context=ctx(habitat_actions))))
    b = asyncio.run(policy.generate(GenerationRequest([], context=ctx(habitat_actions))))
    c = asyncio.run(policy.generate(GenerationRequest([], context=ctx(habitat_actions, seed=1))))
    assert a.text == b.text and parse_plan(a.text, habitat_actions).ok
    assert parse_plan(c.text, habitat_actions).ok


def test_injection_candidates_follow_the_taxonomy(habitat_actions):
    names = [
        "navigate to the sofa",
        "pick up the apple",
        "navigate to the table 1",
        "place at the table 1",
    ]
    found = candidates(names, habitat_actions, random.Random(0))
    kinds = {c.kind for c in found}
    assert kinds == {
        "wrong_object",
        "missing_prerequisite",
        "wrong_receptacle",
        "repeated_state_change",
    }
    for c in found:
        assert c.replacement in habitat_actions.names and c.replacement != c.original


def test_inject_policy_rate_bounds_and_metadata(habitat_actions):
    class Fixed:
        name = "fixed"

        async def generate(self, request):
            ids = [12, 33, 6, 50]
            return Generation(
                json.dumps(
                    {
                        "executable_plan": [
                            {"action_id": i, "action_name": habitat_actions[i]} for i in ids
                        ]
                    }
                )
            )

        async def aclose(self):
            return None

    with pytest.raises(ConfigError):
        InjectPolicy(Fixed(), 1.5)
    always = InjectPolicy(Fixed(), 1.0)
    gen = asyncio.run(always.generate(GenerationRequest([], context=ctx(habitat_actions))))
    inj = gen.metadata["injected"]
    parsed = parse_plan(gen.text, habitat_actions)
    assert parsed.ok and parsed.plan.action_names[inj["index"]] == inj["replacement"]
    never = InjectPolicy(Fixed(), 0.0)
    gen0 = asyncio.run(never.generate(GenerationRequest([], context=ctx(habitat_actions))))
    assert "injected" not in gen0.metadata


def test_expert_needs_the_env_hook():
    actions = ActionSpace.of(["a"])
    with pytest.raises(ConfigError, match="expert_plan"):
        asyncio.run(make_policy("expert").generate(GenerationRequest([], context=ctx(actions))))
