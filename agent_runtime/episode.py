"""The EmbodiedBench episode loop (ENV_REFERENCE §1.4), async, with full step records.

Per call: render the prompt from the whole history, generate, parse. An empty plan ends the
episode. An unusable output costs one of the 10 invalid credits and adds no history (so the next
prompt is the same). A plan runs until its first failed action, the end of the episode, or the
30-step budget; then the loop replans.
"""

from __future__ import annotations

import asyncio
import dataclasses
import time
from dataclasses import dataclass, field
from typing import Any

import gymnasium

from agent_runtime.actions import ActionSpace
from agent_runtime.errors import AgentRuntimeError, ConfigError, MalformedOutput
from agent_runtime.parsing import NamePolicy, parse_plan
from agent_runtime.policies.base import GenerationRequest, Policy, PolicyContext
from agent_runtime.prompting import ChatTurn, EBPromptBuilder, HistoryEntry, PromptOptions, prompt_sha256
from agent_runtime.records import EpisodeRecord, StepRecord, Timings, UsageRecord
from agent_runtime.schemas import constrained_plan_schema, embodied_planning_schema

SchemaMode = str  # "generic" | "constrained" | "none"


@dataclass(frozen=True)
class EpisodeConfig:
    prompt: PromptOptions = field(default_factory=PromptOptions)
    prompt_family: str = "eb_habitat"
    max_steps: int = 30
    max_invalid: int = 10
    name_policy: NamePolicy = "trust-id"
    repair: bool = True
    schema: SchemaMode = "generic"
    max_text_length: int | None = None
    temperature: float = 0.0
    max_tokens: int = 2048

    def __post_init__(self) -> None:
        if self.schema not in ("generic", "constrained", "none"):
            raise ConfigError(f"schema must be generic, constrained or none; got {self.schema!r}")


@dataclass
class EpisodeResult:
    record: EpisodeRecord
    steps: list[StepRecord]
    error: str | None = None


def _response_schema(config: EpisodeConfig, actions: ActionSpace, language_only: bool) -> dict[str, Any] | None:
    if config.schema == "none":
        return None
    if config.schema == "constrained":
        return constrained_plan_schema(actions, language_only, max_text_length=config.max_text_length)
    return embodied_planning_schema(language_only)


def _usage(gen_usage: Any) -> UsageRecord | None:
    if gen_usage is None:
        return None
    return UsageRecord(**dataclasses.asdict(gen_usage))


@dataclass
class _Episode:
    """Mutable loop state of one episode."""

    episode_id: str
    history: list[HistoryEntry] = field(default_factory=list)
    turns: list[ChatTurn] = field(default_factory=list)
    steps: list[StepRecord] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    outcomes: list[bool] = field(default_factory=list)
    planner_steps: int = 0
    output_errors: int = 0
    invalid: int = 0
    env_steps: int = 0
    empty_plan: int = 0
    injected: int = 0
    success: bool = False
    progress: float = 0.0
    subgoal_reward: float = 0.0
    stop_reason: str = ""
    error: str | None = None
    usage: UsageRecord = field(default_factory=UsageRecord)


async def run_episode(
    env: gymnasium.Env[Any, Any],
    policy: Policy,
    episode_id: str,
    config: EpisodeConfig,
    seed: int = 0,
    env_name: str = "",
) -> EpisodeResult:
    """Run one episode to its end; never raises for model or policy failures."""
    started = time.perf_counter()
    obs, info = await asyncio.to_thread(env.reset, seed=seed, options={"episode_id": episode_id})
    actions = ActionSpace.of(info["actions"])
    instruction: str = info["instruction"]
    image_url = obs.get("image_url") if isinstance(obs, dict) else None
    language_only = config.prompt.language_only or image_url is None
    builder = EBPromptBuilder(
        config.prompt_family, dataclasses.replace(config.prompt, language_only=language_only)
    )
    schema = _response_schema(config, actions, language_only)
    expert = getattr(env.unwrapped, "expert_plan", None)
    ep = _Episode(episode_id)
    done = False
    while not done:
        messages, text = builder.messages(
            instruction, actions, ep.history, image_url, ep.turns,
            obs.get("text") if isinstance(obs, dict) else None,
        )
        sha = prompt_sha256(text)
        ctx = PolicyContext(
            episode_id, instruction, actions, tuple(ep.history), ep.planner_steps,
            language_only, expert, seed,
        )
        request = GenerationRequest(
            messages, schema, temperature=config.temperature, max_tokens=config.max_tokens, context=ctx
        )
        call_start = time.perf_counter()
        try:
            gen = await policy.generate(request)
        except AgentRuntimeError as exc:
            ep.error = f"{type(exc).__name__}: {exc}"
            ep.stop_reason = "policy_error"
            ep.steps.append(StepRecord(
                episode_id=episode_id, planner_step=ep.planner_steps, status="policy_error",
                prompt_sha256=sha, parse_error=ep.error,
                timings=Timings(model_s=time.perf_counter() - call_start),
            ))
            break
        model_s = time.perf_counter() - call_start
        ep.planner_steps += 1
        usage = _usage(gen.usage)
        if usage is not None:
            for key in ("prompt_tokens", "completion_tokens", "cached_tokens"):
                setattr(ep.usage, key, getattr(ep.usage, key) + getattr(usage, key))
        parse_start = time.perf_counter()
        result = parse_plan(gen.text, actions, config.name_policy, config.repair)
        head = dict(
            episode_id=episode_id, planner_step=ep.planner_steps - 1, prompt_sha256=sha,
            model_text=gen.text, repairs=list(result.diagnostics.repairs),
            parse_notes=list(result.diagnostics.errors), usage=usage,
            injected=gen.metadata.get("injected"),
        )
        if gen.metadata.get("injected"):
            ep.injected += 1
        if result.plan is None:
            err = result.error
            status = "empty_plan" if result.empty else "invalid_output"
            ep.steps.append(StepRecord(
                **head, status=status, parse_error=str(err), parse_error_kind=getattr(err, "kind", None),
                action_id=-2 if result.empty else -1, reward=0.0 if result.empty else -1.0,
                timings=Timings(model_s=model_s, runtime_s=time.perf_counter() - parse_start),
            ))
            if result.empty:
                ep.empty_plan = 1
                ep.stop_reason = "empty_plan"
                break
            ep.invalid += 1
            ep.rewards.append(-1.0)
            ep.output_errors += isinstance(err, MalformedOutput)
            if ep.invalid >= config.max_invalid:
                ep.stop_reason = "invalid_limit"
                break
            continue
        if config.prompt.chat_history:
            ep.turns.append(ChatTurn(text, image_url, gen.text))
        runtime_s = time.perf_counter() - parse_start
        budget = config.max_steps - ep.env_steps
        for k, action_id in enumerate(result.plan.action_ids[:budget]):
            env_start = time.perf_counter()
            obs, reward, terminated, truncated, info = await asyncio.to_thread(env.step, action_id)
            env_s = time.perf_counter() - env_start
            ok = bool(info.get("action_success", info.get("last_action_success", 0)))
            feedback = str(info.get("feedback", info.get("env_feedback", "")))
            ep.history.append(HistoryEntry(action_id, feedback))
            ep.outcomes.append(ok)
            ep.rewards.append(float(reward))
            ep.subgoal_reward += float(info.get("subgoal_reward", reward))
            ep.invalid += 0 if ok else 1
            ep.success = bool(info.get("task_success", False))
            ep.progress = float(info.get("task_progress", ep.progress))
            image_url = obs.get("image_url") if isinstance(obs, dict) else None
            first = k == 0
            ep.steps.append(StepRecord(
                **(head if first else {
                    "episode_id": episode_id, "planner_step": ep.planner_steps - 1,
                    "prompt_sha256": sha, "injected": head["injected"],
                }),
                status="ok", plan_index=k, env_step=ep.env_steps,
                reasoning=result.plan.fields.get("reasoning_and_reflection") if first else None,
                action_id=action_id, action_name=actions[action_id], feedback=feedback,
                success=ok, reward=float(reward), task_progress=ep.progress,
                timings=Timings(model_s=model_s if first else 0.0, env_s=env_s,
                                runtime_s=runtime_s if first else 0.0),
            ))
            ep.env_steps += 1
            if terminated or truncated:
                done = True
                ep.stop_reason = "success" if ep.success else ("truncated" if truncated else "terminated")
                break
            if not ok:
                break
        if not done and ep.env_steps >= config.max_steps:
            done, ep.stop_reason = True, "step_limit"
        elif not done and ep.invalid >= config.max_invalid:
            done, ep.stop_reason = True, "invalid_limit"
    return EpisodeResult(_episode_record(ep, info, instruction, env_name, policy.name, started), ep.steps, ep.error)


def _episode_record(
    ep: _Episode, info: dict[str, Any], instruction: str, env_name: str, policy: str, started: float
) -> EpisodeRecord:
    split = str(info.get("split", ep.episode_id.partition("/")[0]))
    return EpisodeRecord(
        episode_id=ep.episode_id,
        split=split,
        instruction=instruction,
        success=ep.success,
        task_success=1.0 if ep.success else 0.0,
        task_progress=1.0 if ep.success else ep.progress,
        num_steps=ep.env_steps,
        planner_steps=ep.planner_steps,
        planner_output_error=ep.output_errors,
        num_invalid_actions=ep.invalid,
        num_invalid_action_ratio=ep.invalid / ep.env_steps if ep.env_steps else 0.0,
        empty_plan=ep.empty_plan,
        reward=sum(ep.rewards) / len(ep.rewards) if ep.rewards else 0.0,
        subgoal_reward=ep.subgoal_reward,
        stop_reason=ep.stop_reason or "unknown",
        episode_elapsed_seconds=time.perf_counter() - started,
        failed_actions=sum(1 for o in ep.outcomes if not o),
        injected_failures=ep.injected,
        env=env_name,
        policy=policy,
        usage=ep.usage,
        action_outcomes=ep.outcomes,
    )
