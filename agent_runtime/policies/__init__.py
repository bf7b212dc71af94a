"""Policies by name, imported lazily (like `gymnasium.make`): `make_policy("expert")`."""

from __future__ import annotations

import importlib
import inspect
from typing import Any

from agent_runtime.errors import UnknownPolicy
from agent_runtime.policies.base import (
    Generation,
    GenerationRequest,
    Policy,
    PolicyContext,
    Usage,
)
from agent_runtime.policies.inject import InjectPolicy

# name -> "module:factory"; factories take keyword options.
REGISTRY: dict[str, str] = {
    "expert": "agent_runtime.policies.expert:ExpertPolicy",
    "random": "agent_runtime.policies.random_policy:RandomPolicy",
    # One base URL: OpenAIPolicy; several: a ReplicaPool over them.
    "openai": "agent_runtime.policies.replicas:openai_policy",
    "replay": "agent_runtime.policies.replay:ReplayPolicy",
    "vllm": "agent_runtime.policies.vllm_backend:VLLMPolicy",
    "llamacpp": "agent_runtime.policies.llamacpp:LlamaCppPolicy",
}


def registered() -> list[str]:
    return sorted(["http://HOST:PORT", *("replay:FILE" if n == "replay" else n for n in REGISTRY)])


def _accepted(factory: Any, options: dict[str, Any]) -> dict[str, Any]:
    """The backend options the factory declares (all of them if it takes **kwargs): a backend
    names what it uses, and the scripted policies take none."""
    params = inspect.signature(factory).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return options
    return {k: v for k, v in options.items() if k in params}


def make_policy(spec: str, inject_failures: float = 0.0, **options: Any) -> Policy:
    """Build a policy from `spec` ('expert', 'random', 'openai', 'replay:FILE')."""
    if spec.startswith(("http://", "https://")):
        from agent_runtime.policies.remote import RemotePolicy

        remote: Policy = RemotePolicy(spec, **options)
        return InjectPolicy(remote, inject_failures) if inject_failures > 0 else remote
    name, _, arg = spec.partition(":")
    if name not in REGISTRY or (name == "replay") != bool(arg):
        raise UnknownPolicy(spec, registered())
    module_name, _, attr = REGISTRY[name].partition(":")
    factory = getattr(importlib.import_module(module_name), attr)
    args = (arg,) if arg else ()
    policy: Policy = factory(*args, **_accepted(factory, options))
    return InjectPolicy(policy, inject_failures) if inject_failures > 0 else policy


__all__ = [
    "Generation",
    "GenerationRequest",
    "Policy",
    "PolicyContext",
    "REGISTRY",
    "Usage",
    "make_policy",
    "registered",
]
