"""infuser-runtime core: prompts, parsing, the episode loop, policies, runner and metrics.

Importing this package loads no adapter, simulator, model engine or web server.
"""

from __future__ import annotations

from agent_runtime.actions import ActionSpace
from agent_runtime.envs import make_env, resolve_env
from agent_runtime.episode import EpisodeConfig, EpisodeResult, run_episode
from agent_runtime.errors import AgentRuntimeError, MissingDependency
from agent_runtime.parsing import ParseResult, parse_plan
from agent_runtime.policies import make_policy
from agent_runtime.prompting import EBPromptBuilder, HistoryEntry, PromptOptions
from agent_runtime.records import EpisodeRecord, StepRecord
from agent_runtime.schemas import constrained_plan_schema, embodied_planning_schema

__version__ = "0.1.0"

__all__ = [
    "ActionSpace",
    "AgentRuntimeError",
    "EBPromptBuilder",
    "EpisodeConfig",
    "EpisodeRecord",
    "EpisodeResult",
    "HistoryEntry",
    "MissingDependency",
    "ParseResult",
    "PromptOptions",
    "StepRecord",
    "constrained_plan_schema",
    "embodied_planning_schema",
    "make_env",
    "make_policy",
    "parse_plan",
    "resolve_env",
    "run_episode",
]
