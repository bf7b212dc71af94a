"""One EmbodiedBench episode's synthesis (paper §2, appendix G): reasoning for every expert
step, failures injected at eligible steps with probability rho and executed in the simulator
from the exact pre-failure state, recovery reasoning guided by the expert's plan from there."""

from __future__ import annotations

import asyncio
import random
from typing import Any, Protocol

from agent_runtime.envs import resolve_env
from agent_runtime.formats.eb.synth.annotate import Candidate
from agent_runtime.formats.eb.synth.examples import failure_example, success_example
from agent_runtime.formats.eb.synth.trajectory import (
    FailureOutcome,
    Trajectory,
    collect,
    execute_failure,
)
from agent_runtime.synth.examples import Example
from agent_runtime.synth.records import Annotation, Rejections, trajectory_summary


class Annotator(Protocol):
    name: str

    async def expert(self, traj: Trajectory, t: int, rejections: Rejections) -> Annotation: ...

    async def recovery(
        self,
        traj: Trajectory,
        t: int,
        failure: FailureOutcome,
        guidance: bool,
        rejections: Rejections,
    ) -> Annotation: ...


class Injector(Protocol):
    name: str

    async def candidate(
        self, traj: Trajectory, t: int, rng: random.Random, rejections: Rejections
    ) -> Candidate: ...


async def synthesize_episode(
    config: Any,
    episode_id: str,
    annotator: Annotator,
    injector: Injector,
    rng: random.Random,
) -> tuple[dict[str, Any], list[Example], Rejections]:
    family = resolve_env(config.env).prompt_family
    rejections = Rejections()
    traj = await asyncio.to_thread(collect, config.env, episode_id, config.seed, config.source)
    summary = trajectory_summary(episode_id, traj.split, len(traj.steps), traj.success)
    if "skipped" in summary:
        return summary, [], rejections
    examples = [
        success_example(traj, t, await annotator.expert(traj, t, rejections), family, config.n_shot)
        for t in range(len(traj.steps))
    ]
    eligible = range(1, len(traj.steps) - 1)  # never the first or the last step (appendix G.1)
    for t in [t for t in eligible if rng.random() < config.rho]:
        cand = await injector.candidate(traj, t, rng, rejections)
        failure = await asyncio.to_thread(execute_failure, traj, t, cand.action_id, config.seed)
        if not failure.recovery or not failure.recovered:
            rejections.add(
                "recovery_plan",
                episode_id,
                t,
                "the expert found no recovery from the failure state",
            )
            continue
        annotation = await annotator.recovery(traj, t, failure, config.guidance, rejections)
        examples.append(
            failure_example(
                traj,
                t,
                failure,
                annotation,
                family,
                config.guidance,
                config.layout,
                {
                    "failure_kind": cand.kind,
                    "injector": cand.source,
                    "injector_reasoning": cand.reasoning,
                },
                config.n_shot,
            )
        )
        summary["failures"] += 1
    return summary, examples, rejections
