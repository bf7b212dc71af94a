"""`--executor process`: envs in worker processes give the async executor's results; a worker
that dies or hangs has its episode rerun once; options are checked before any work."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import sys

import pytest

from agent_runtime.cli import run_main
from agent_runtime.errors import ConfigError, MissingDependency, WorkerLost
from agent_runtime.executors import EnvFactory, ExecutorSpec, make_executor
from agent_runtime.executors.pool import WorkerExecutor
from agent_runtime.executors.process import ProcessBackend
from agent_runtime.executors.ray_backend import actor_options, capacity
from agent_runtime.options import RunOptions
from tests.executors.executor_checks import (
    KillingExpert,
    config,
    episodes,
    finished_steps,
    killed_run,
    read_jsonl,
    run,
    run_on,
)
from tests.fakes.worker_envs import FaultFactory


@pytest.fixture(scope="module")
def async_habitat(tmp_path_factory):
    out = tmp_path_factory.mktemp("async") / "run"
    outcome = run(config(out))
    assert outcome.complete and len(outcome.records) == 20
    return out


def test_process_executor_gives_the_async_results(tmp_path, async_habitat):
    out = tmp_path / "process"
    outcome = run(config(out, kind="process", workers=2))
    assert outcome.complete
    assert episodes(out) == episodes(async_habitat)
    assert finished_steps(out) == finished_steps(async_habitat)
    executor = outcome.summary["executor"]
    assert executor["executor"] == "process" and executor["env_workers"] == 2
    assert executor["worker_faults"] == 0


@pytest.mark.parametrize("env", ["alfred", "minecraft", "omnigibson"])
def test_process_executor_other_envs(tmp_path, env):
    """The expert reads the simulator through the proxy (expert_plan / expert_action), and the
    VAB loop reads max_rounds through it."""
    a = run(config(tmp_path / "a", env=env, episodes=6))
    p = run(config(tmp_path / "p", env=env, episodes=6, kind="process", workers=2))
    assert a.complete and p.complete
    assert episodes(tmp_path / "p") == episodes(tmp_path / "a")
    assert finished_steps(tmp_path / "p") == finished_steps(tmp_path / "a")


def test_killed_worker_reruns_its_episode_once(tmp_path, async_habitat):
    """The Done-when check on the process executor: kill -9 of a worker mid-episode."""
    out = tmp_path / "killed"
    outcome, executor = killed_run(out, "process")
    assert outcome.complete, outcome.errors
    rows = read_jsonl(out / "episodes.jsonl")
    assert len(rows) == 20 and len({r["episode_id"] for r in rows}) == 20
    # The dead attempt had sent no env step back: the rerun is the episode's only attempt.
    assert episodes(out) == episodes(async_habitat)
    assert finished_steps(out) == finished_steps(async_habitat)
    assert executor.faults == 1  # (its replacement may still be starting when the run ends)
    assert read_jsonl(out / "errors.jsonl") == []


class KillingTheIdleWorker(KillingExpert):
    """At the first call of `target`, kill the worker that is not running it (idle: with
    concurrency 1 only one worker is leased)."""

    async def generate(self, request):
        ctx = request.context
        if ctx is not None and ctx.episode_id == self.target and self.killed is None:
            busy = self.executor.pid_of(self.target)
            (idle,) = [p for p in self.executor.worker_pids() if p != busy]
            os.kill(idle, signal.SIGKILL)
            self.killed = idle
        return await self.inner.generate(request)


def test_a_worker_killed_while_idle_is_found_at_its_next_episode(tmp_path, async_habitat):
    out = tmp_path / "idle"
    killers = []

    def killer(executor):
        killers.append(KillingTheIdleWorker(executor, "base/1"))
        return killers[-1]

    cfg = config(out, kind="process", workers=2, concurrency=1)
    outcome, executor = run_on(cfg, policy=killer)
    assert killers[0].killed is not None and outcome.complete
    assert episodes(out) == episodes(async_habitat)
    assert read_jsonl(out / "errors.jsonl") == []  # its next episode died at reset: no trace
    assert executor.faults == 1


def test_worker_death_after_steps_keeps_them_unfinished(tmp_path, async_habitat):
    """A worker that dies after two steps came back: those steps stay in steps.jsonl marked
    unfinished (attempt 1), the rerun from reset is attempt 2, and the metrics count only it."""
    target = "base/2"
    out = tmp_path / "self-kill"
    marker = tmp_path / "killed-once"
    factory = FaultFactory(target, at_step=2, fault="kill", marker=str(marker))
    outcome, _ = run_on(config(out, kind="process", workers=2), factory)
    assert marker.exists() and outcome.complete
    assert episodes(out, drop=("attempt",)) == episodes(async_habitat, drop=("attempt",))
    by_id = {r["episode_id"]: r for r in read_jsonl(out / "episodes.jsonl")}
    assert by_id[target]["attempt"] == 2 and len(by_id) == 20
    assert {r["attempt"] for i, r in by_id.items() if i != target} == {1}
    steps = read_jsonl(out / "steps.jsonl")
    dead = [s for s in steps if s["episode_id"] == target and s["attempt"] == 1]
    assert [s["env_step"] for s in dead] == [0, 1] and all(s["unfinished"] for s in dead)
    assert finished_steps(out) == finished_steps(async_habitat)
    (error,) = read_jsonl(out / "errors.jsonl")
    assert error["episode_id"] == target and error["attempt"] == 1
    assert error["executed_steps"] == 2 and error["error"].startswith("WorkerLost: ")
    assert "SIGKILL" in error["error"]
    base = json.loads((async_habitat / "summary.json").read_text())
    assert outcome.summary["success_rate"] == base["success_rate"]
    assert outcome.summary["episodes"] == base["episodes"] == 20


@pytest.mark.slow
def test_hung_worker_is_replaced(tmp_path, async_habitat):
    out = tmp_path / "hang"
    marker = tmp_path / "hung-once"
    # One worker: the rerun waits for the replacement, so it is checked too.
    cfg = config(out, kind="process", workers=1, env_timeout=1.0)
    factory = FaultFactory("spatial_relationship/0", at_step=0, fault="hang", marker=str(marker))
    outcome, executor = run_on(cfg, factory)
    assert marker.exists() and outcome.complete
    assert episodes(out) == episodes(async_habitat)
    assert executor.replaced == 1
    assert outcome.summary["executor"]["worker_faults"] == 1


def test_an_episode_that_always_kills_its_worker_ends_as_an_error(tmp_path):
    """After the reruns are used up the episode is errored (exit 1, --resume reruns it); the
    other episodes finish."""
    out = tmp_path / "poison"
    cfg = config(out, episodes=6, kind="process", workers=2, max_worker_faults=1)
    outcome, _ = run_on(cfg, FaultFactory("common_sense/0", at_step=1, fault="kill"))
    assert not outcome.complete and set(outcome.errors) == {"common_sense/0"}
    assert len(outcome.records) == 5
    errors = read_jsonl(out / "errors.jsonl")
    assert [e["attempt"] for e in errors] == [1, 2]  # each dead attempt had sent a step back
    assert all(e["episode_id"] == "common_sense/0" for e in errors)
    steps = read_jsonl(out / "steps.jsonl")
    assert all(s["unfinished"] for s in steps if s["episode_id"] == "common_sense/0")


def test_env_errors_in_a_worker_read_as_in_process(tmp_path):
    """An env exception crosses the process boundary as itself: the same error as async (and,
    being the env's own failure, not a worker fault: no rerun)."""
    factory = FaultFactory("common_sense/0", at_step=1, fault="raise")
    found = {}
    for kind, workers in (("async", None), ("process", 2)):
        out = tmp_path / kind
        outcome, _ = run_on(config(out, episodes=4, kind=kind, workers=workers), factory)
        unfinished = [s for s in read_jsonl(out / "steps.jsonl") if s["unfinished"]]
        found[kind] = (outcome.errors, episodes(out), [s["env_step"] for s in unfinished])
    assert found["async"] == found["process"]
    errors, _, unfinished = found["process"]
    assert errors == {
        "common_sense/0": "internal error: RuntimeError: simulated simulator failure at step 1"
    }
    assert unfinished == [0]


def test_a_worker_that_cannot_make_its_env_fails_the_start():
    executor = make_executor(ExecutorSpec(kind="process", workers=1), EnvFactory("EB-Nope-v0"))
    with pytest.raises(ConfigError, match="unknown environment"):
        asyncio.run(executor.start())


def test_the_pool_says_when_no_worker_is_left(tmp_path):
    """Replacements that cannot start leave the pool empty: the episode errors, no hang."""

    class Flaky(ProcessBackend):
        spawned = 0

        async def spawn(self):
            Flaky.spawned += 1
            if Flaky.spawned > 1:
                raise WorkerLost("cannot start a worker here")
            return await super().spawn()

    spec = ExecutorSpec(kind="process", workers=1, max_worker_faults=2)
    factory = FaultFactory("base/0", at_step=0, fault="kill")
    executor = WorkerExecutor(Flaky(factory, spec), spec)
    cfg = config(tmp_path / "out", episodes=2, kind="process", workers=1, concurrency=1)
    outcome = run(cfg, executor=executor)
    assert set(outcome.errors) == {"base/0", "common_sense/0"}
    errors = read_jsonl(tmp_path / "out" / "errors.jsonl")
    assert all("no env worker is left" in e["error"] for e in errors[-1:])


# -- the CLI ----------------------------------------------------------------------------------
def _cli(*args: str) -> int:
    return run_main([*args, "--no-progress", "--no-report"])


@pytest.mark.slow
def test_agent_run_process_executor_and_resume(tmp_path, capsys):
    a, p = tmp_path / "a", tmp_path / "p"
    assert _cli("--episodes", "12", "--seed", "3", "--out", str(a)) == 0
    assert _cli("--episodes", "6", "--seed", "3", "--out", str(p), "--executor", "process") == 0
    # Resuming on another executor (executor options may change on --resume).
    code = _cli(
        "--resume",
        "--out",
        str(p),
        "--episodes",
        "12",
        "--executor",
        "process",
        "--env-workers",
        "2",
        "--env-timeout",
        "120",
    )
    assert code == 0
    assert episodes(p) == episodes(a)
    config_json = json.loads((p / "config.json").read_text())
    assert config_json["options"]["executor"] == "process"
    assert config_json["resumes"][-1]["options"]["env_workers"] == 2
    assert "already finished" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args, message",
    [
        (["--env-workers", "2"], "--env-workers applies to --executor process or ray"),
        (["--env-timeout", "5"], "--env-timeout applies to --executor process or ray"),
        (
            ["--executor", "process", "--ray-address", "auto"],
            "--ray-address applies to --executor ray",
        ),
        (
            ["--executor", "process", "--worker-resources", '{"GPU": 1}'],
            "--worker-resources applies",
        ),
        (["--executor", "ray", "--worker-resources", "GPU=1"], "must be a JSON object"),
        (["--executor", "ray", "--worker-resources", '{"GPU": -1}'], "finite amount >= 0"),
        (["--executor", "ray", "--worker-resources", '["GPU"]'], "must be a JSON object"),
        (["--executor", "process", "--env-workers", "0"], "--env-workers"),
        (["--executor", "process", "--env-timeout", "0"], "--env-timeout"),
    ],
)
def test_bad_executor_options_exit_2(tmp_path, capsys, args, message):
    assert _cli("--episodes", "2", "--out", str(tmp_path / "x"), *args) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_ray_executor_without_ray_names_the_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    assert _cli("--episodes", "2", "--out", str(tmp_path / "x"), "--executor", "ray") == 2
    err = capsys.readouterr().err
    assert "infuser-runtime[ray]" in err and not (tmp_path / "x").exists()
    with pytest.raises(MissingDependency):
        make_executor(ExecutorSpec(kind="ray"), EnvFactory("EB-Habitat-v0"))


def test_worker_resources_map_to_ray_actor_options():
    assert actor_options({}) == {"num_cpus": 1.0}
    assert actor_options({"GPU": 0.25, "CPU": 2, "memory": 4e9, "sim_slot": 1}) == {
        "num_cpus": 2.0,
        "num_gpus": 0.25,
        "memory": 4_000_000_000,
        "resources": {"sim_slot": 1.0},
    }
    cluster = {"CPU": 16.0, "GPU": 2.0, "memory": 1e11}
    assert capacity(cluster, {}) == 16
    assert capacity(cluster, {"GPU": 0.25}) == 8
    assert capacity(cluster, {"GPU": 0.25, "CPU": 4}) == 4
    assert capacity({"CPU": 2.0}, {"GPU": 1}) == 0


def test_executor_options_are_saved_and_free_on_resume():
    o = RunOptions(executor="ray", env_workers=4, worker_resources={"GPU": 0.5})
    saved = o.saved()
    assert saved["executor"] == "ray" and saved["worker_resources"] == {"GPU": 0.5}
    for name in ("executor", "env_workers", "ray_address", "worker_resources", "env_timeout"):
        assert name not in RunOptions.resume_fields()
