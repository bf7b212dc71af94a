"""infuser-runtime: serve INFUSER-style embodied policies and evaluate them the way EmbodiedBench
and VisualAgentBench do.

    import agent_runtime as ar
    result = ar.evaluate(env="habitat", policy="expert", episodes=5)
    print(result.success_rate)

Importing this package loads no adapter, simulator, model engine or web server. The names in
`__all__` are the public API (a test guards them, as httpx's does).
"""

from __future__ import annotations

from agent_runtime.actions import ActionSpace
from agent_runtime.api import RunResult, aevaluate, evaluate
from agent_runtime.envs import make_env, resolve_env
from agent_runtime.errors import (
    AgentRuntimeError,
    BackendAuthError,
    BackendError,
    BackendTimeout,
    ConfigError,
    MissingDependency,
    PlanParseError,
    ResultsError,
)
from agent_runtime.formats.base import EpisodeResult
from agent_runtime.formats.eb.episode import EpisodeConfig, run_episode
from agent_runtime.formats.eb.parsing import ParseResult, parse_plan
from agent_runtime.formats.eb.prompting import EBPromptBuilder, HistoryEntry, PromptOptions
from agent_runtime.formats.eb.schemas import constrained_plan_schema, embodied_planning_schema
from agent_runtime.options import (
    PromptCommandOptions,
    RunOptions,
    ServeOptions,
    SynthOptions,
    TrainOptions,
)
from agent_runtime.policies import make_policy
from agent_runtime.policies.base import Generation, GenerationRequest, Policy, PolicyContext
from agent_runtime.provenance import package_version
from agent_runtime.records import EpisodeRecord, StepRecord
from agent_runtime.runner import RunConfig, RunOutcome, run_episodes

__version__ = package_version()  # from the installed metadata: pyproject.toml is the one source

__all__ = [
    "ActionSpace",
    "AgentRuntimeError",
    "BackendAuthError",
    "BackendError",
    "BackendTimeout",
    "ConfigError",
    "EBPromptBuilder",
    "EpisodeConfig",
    "EpisodeRecord",
    "EpisodeResult",
    "Generation",
    "GenerationRequest",
    "HistoryEntry",
    "MissingDependency",
    "ParseResult",
    "PlanParseError",
    "Policy",
    "PolicyContext",
    "PromptCommandOptions",
    "PromptOptions",
    "ResultsError",
    "RunConfig",
    "RunOptions",
    "RunOutcome",
    "RunResult",
    "ServeOptions",
    "StepRecord",
    "SynthOptions",
    "TrainOptions",
    "__version__",
    "aevaluate",
    "constrained_plan_schema",
    "embodied_planning_schema",
    "evaluate",
    "make_env",
    "make_policy",
    "parse_plan",
    "resolve_env",
    "run_episode",
    "run_episodes",
]
