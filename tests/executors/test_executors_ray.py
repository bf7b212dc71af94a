"""`--executor ray` on a local Ray cluster (`ray.init(num_cpus=2)`): the async executor's
results, and a worker process killed mid-run has its episode rerun once. Skipped without the
`ray` extra (CI installs it)."""

from __future__ import annotations

import json

import pytest

from agent_runtime.cli import run_main
from agent_runtime.executors import EnvFactory
from agent_runtime.executors.pool import WorkerExecutor
from agent_runtime.executors.ray_backend import RayBackend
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

ray = pytest.importorskip("ray")
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def cluster():
    if ray.is_initialized():
        ray.shutdown()
    ray.init(num_cpus=2, include_dashboard=False)
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def async_habitat(tmp_path_factory):
    out = tmp_path_factory.mktemp("async") / "run"
    assert run(config(out)).complete
    return out


def test_killed_ray_worker_reruns_its_episode_once(cluster, tmp_path, async_habitat):
    """Done when: 20 EB-Habitat episodes on 2 Ray env workers, one worker process killed (kill
    -9) mid-episode: 20 unique episodes, complete (rc 0), the async executor's results."""
    out = tmp_path / "killed"
    outcome, executor = killed_run(out, "ray")
    assert outcome.complete, outcome.errors
    rows = read_jsonl(out / "episodes.jsonl")
    assert len(rows) == 20 and len({r["episode_id"] for r in rows}) == 20
    assert episodes(out) == episodes(async_habitat)
    assert finished_steps(out) == finished_steps(async_habitat)
    assert executor.faults == 1
    assert outcome.summary["executor"]["executor"] == "ray"
    assert outcome.summary["executor"]["transport"] == "channel"


def test_env_calls_as_ray_actor_calls(cluster, tmp_path, async_habitat):
    """The transport used through Ray Client (no direct channel): the same results, and a
    worker killed mid-episode is seen through Ray (ActorDiedError)."""
    out = tmp_path / "calls"
    cfg = config(out, kind="ray", workers=2, env_timeout=60.0)
    backend = RayBackend(EnvFactory(cfg.env), cfg.executor, transport="calls")
    executor = WorkerExecutor(backend, cfg.executor)
    policy = KillingExpert(executor, "visual_appearance/2")
    outcome = run(cfg, policy=policy, executor=executor)
    assert outcome.complete and policy.killed is not None
    assert episodes(out) == episodes(async_habitat)
    assert outcome.summary["executor"]["transport"] == "calls"
    assert outcome.summary["executor"]["worker_faults"] == 1


def test_ray_worker_death_after_steps_keeps_them_unfinished(cluster, tmp_path, async_habitat):
    target = "complex_instruction/1"
    out = tmp_path / "self-kill"
    marker = tmp_path / "once"
    factory = FaultFactory(target, at_step=1, fault="kill", marker=str(marker))
    outcome, _ = run_on(config(out, kind="ray", workers=2), factory)
    assert marker.exists() and outcome.complete
    assert episodes(out, drop=("attempt",)) == episodes(async_habitat, drop=("attempt",))
    assert finished_steps(out) == finished_steps(async_habitat)
    dead = [s for s in read_jsonl(out / "steps.jsonl") if s["attempt"] == 1 and s["unfinished"]]
    assert {s["episode_id"] for s in dead} == {target} and [s["env_step"] for s in dead] == [0]
    (error,) = read_jsonl(out / "errors.jsonl")
    assert error["episode_id"] == target and error["error"].startswith("WorkerLost: ")


def test_hung_ray_worker_is_replaced(cluster, tmp_path, async_habitat):
    out = tmp_path / "hang"
    marker = tmp_path / "once"
    factory = FaultFactory("base/3", at_step=0, fault="hang", marker=str(marker))
    outcome, executor = run_on(config(out, kind="ray", workers=1, env_timeout=2.0), factory)
    assert marker.exists() and outcome.complete
    assert episodes(out) == episodes(async_habitat)
    assert executor.replaced == 1 and executor.faults == 1


def test_agent_run_on_ray(cluster, tmp_path, async_habitat):
    """The CLI on the cluster this process joined (left running), with per-worker resources."""
    out = tmp_path / "cli"
    code = run_main(
        [
            "--episodes", "20", "--seed", "7", "--concurrency", "4", "--out", str(out),
            "--executor", "ray", "--env-workers", "2", "--worker-resources", '{"CPU": 1}',
            "--no-progress", "--no-report",
        ]
    )  # fmt: skip
    assert code == 0
    assert episodes(out) == episodes(async_habitat)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["executor"]["env_workers"] == 2
    assert ray.is_initialized()


def test_an_unreachable_channel_falls_back_to_ray_calls(cluster, tmp_path, monkeypatch):
    import agent_runtime.executors.ray_backend as rb

    def refused(address, authkey):
        raise ConnectionRefusedError(f"nothing at {address} (a firewall)")

    monkeypatch.setattr(rb, "_connect", refused)
    out = tmp_path / "fallback"
    outcome = run(config(out, episodes=4, kind="ray", workers=2))
    assert outcome.complete and outcome.summary["executor"]["transport"] == "calls"
    assert len(read_jsonl(out / "episodes.jsonl")) == 4
