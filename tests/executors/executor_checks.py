"""Shared by the executor tests (process and Ray): runs, comparisons, and a killing policy."""

from __future__ import annotations

import asyncio
import json
import os
import signal
from pathlib import Path
from typing import Any

from agent_runtime.envs import episode_ids, resolve_env
from agent_runtime.executors import EnvFactory, ExecutorSpec, make_executor
from agent_runtime.policies import make_policy
from agent_runtime.policies.base import Generation, GenerationRequest
from agent_runtime.results import load_results
from agent_runtime.runner import RunConfig, RunOutcome, run_episodes

# Fields that depend on time, not on what happened.
TIMING_FIELDS = ("episode_elapsed_seconds",)


def config(out: Path, env: str = "habitat", episodes: int = 20, **spec: Any) -> RunConfig:
    info = resolve_env(env)
    return RunConfig(
        env=info.env_id,
        episode_ids=episode_ids(info, episodes),
        out_dir=out,
        concurrency=int(spec.pop("concurrency", 4)),
        seed=7,
        description={"options": {"policy": "expert"}},
        executor=ExecutorSpec(**spec),
    )


def run(cfg: RunConfig, policy: Any = None, executor: Any = None) -> RunOutcome:
    """Run `cfg` (on `executor` if given, which is closed afterwards)."""

    async def go() -> RunOutcome:
        p = policy or make_policy("expert")
        try:
            return await run_episodes(cfg, p, executor=executor)
        finally:
            if executor is not None:
                await executor.aclose()
            await p.aclose()

    return asyncio.run(go())


def episodes(out: Path, drop: tuple[str, ...] = ()) -> list[dict[str, Any]]:
    """episodes.jsonl without its timings, in episode order (executors finish in any order)."""
    rows = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    for row in rows:
        for key in (*TIMING_FIELDS, *drop):
            row.pop(key, None)
    return sorted(rows, key=lambda r: r["episode_id"])


def finished_steps(out: Path) -> list[dict[str, Any]]:
    """The steps the metrics read, without timings and attempt numbers."""
    rows = load_results(out).steps
    for row in rows:
        row.pop("timings", None)
        row.pop("attempt", None)
    return sorted(rows, key=lambda r: (r["episode_id"], r["planner_step"], r["plan_index"] or 0))


def read_jsonl(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


class KillingExpert:
    """The expert, except that at the first call of `target` it kills (SIGKILL) the worker
    process that holds that episode's env: a worker dying mid-episode."""

    name = "expert"

    def __init__(self, executor: Any, target: str) -> None:
        self.inner = make_policy("expert")
        self.executor = executor
        self.target = target
        self.killed: int | None = None

    async def generate(self, request: GenerationRequest) -> Generation:
        ctx = request.context
        if ctx is not None and ctx.episode_id == self.target and self.killed is None:
            pid = self.executor.pid_of(self.target)
            assert pid is not None and pid != os.getpid()
            os.kill(pid, signal.SIGKILL)
            self.killed = pid
        return await self.inner.generate(request)

    async def aclose(self) -> None:
        await self.inner.aclose()


def run_on(cfg: RunConfig, factory: Any = None, policy: Any = None) -> tuple[RunOutcome, Any]:
    """Run `cfg` on an executor made here (envs from `factory`); return it for inspection.
    `policy` may be a callable taking the executor."""
    executor = make_executor(cfg.executor, factory or EnvFactory(cfg.env))
    chosen = policy(executor) if callable(policy) else policy

    async def go() -> RunOutcome:
        p = chosen or make_policy("expert")
        try:
            return await run_episodes(cfg, p, executor=executor)
        finally:
            await executor.aclose()
            await p.aclose()

    return asyncio.run(go()), executor


def killed_run(out: Path, kind: str, target: str = "common_sense/1") -> tuple[RunOutcome, Any]:
    """20 episodes on 2 workers; the worker holding `target` is killed at its first call."""
    killers: list[KillingExpert] = []

    def killer(executor: Any) -> KillingExpert:
        killers.append(KillingExpert(executor, target))
        return killers[-1]

    outcome, executor = run_on(config(out, kind=kind, workers=2), policy=killer)
    assert killers[0].killed is not None
    return outcome, executor
