"""A backend added to the registry gets the shared backend options its factory names."""

from __future__ import annotations

import asyncio
from typing import Any

import pytest

from agent_runtime import policies
from agent_runtime.errors import UnknownPolicy
from agent_runtime.options import RunOptions
from agent_runtime.policies.base import Generation, GenerationRequest


class ToyBackend:
    """A backend as a newcomer writes one: it names the options it uses."""

    def __init__(self, model: str, base_url: str | None = None, timeout: float = 1.0) -> None:
        self.model, self.base_url, self.timeout = model, base_url, timeout
        self.name = f"toy:{model}"

    async def generate(self, request: GenerationRequest) -> Generation:
        return Generation(text='{"executable_plan": []}')


def test_a_new_backend_gets_the_options_it_names(monkeypatch):
    monkeypatch.setitem(policies.REGISTRY, "toy", f"{__name__}:ToyBackend")
    options = RunOptions(
        env="habitat", policy="toy", model="m1", base_url=["http://h:1/v1"], timeout=7.0
    )
    policy: Any = policies.make_policy("toy", **options.policy_kwargs())
    assert (policy.model, policy.base_url, policy.timeout) == ("m1", "http://h:1/v1", 7.0)
    text = asyncio.run(policy.generate(GenerationRequest([], None))).text
    assert text == '{"executable_plan": []}'


def test_scripted_policies_take_no_backend_options():
    options = RunOptions(env="habitat", policy="random", model="ignored")
    assert policies.make_policy("random", **options.policy_kwargs()).name == "random"


def test_unknown_policy_names_the_known_ones():
    with pytest.raises(UnknownPolicy, match="expert"):
        policies.make_policy("nope")
