from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from agent_runtime.cli import run_main
from tests.conftest import REPO, read_jsonl
from tests.fakes.openai_server import FakeOpenAIServer


def agent_run(*args: str) -> int:
    return run_main([*args, "--no-progress"])


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def test_expert_run_writes_the_results_directory(tmp_path, capsys):
    out = tmp_path / "run"
    assert agent_run("--env", "habitat", "--episodes", "50", "--out", str(out)) == 0
    s = summary(out)
    assert s["episodes"] == 50 and s["success_rate"] >= 0.95
    assert set(s["splits"]) == {
        "base",
        "common_sense",
        "complex_instruction",
        "spatial_relationship",
        "visual_appearance",
        "long_horizon",
    }
    for key in ("env", "policy", "parse_errors", "invalid_action_ratio", "wall_seconds"):
        assert key in s
    episodes = read_jsonl(out / "episodes.jsonl")
    assert len(episodes) == 50 and len({e["episode_id"] for e in episodes}) == 50
    for key in (
        "episode_id",
        "split",
        "instruction",
        "success",
        "task_success",
        "task_progress",
        "num_steps",
        "planner_steps",
        "planner_output_error",
        "num_invalid_actions",
        "num_invalid_action_ratio",
        "empty_plan",
        "reward",
        "subgoal_reward",
    ):
        assert key in episodes[0]
    steps = read_jsonl(out / "steps.jsonl")
    assert sum(e["num_steps"] for e in episodes) == len(
        [s for s in steps if s["env_step"] is not None]
    )
    assert json.loads((out / "config.json").read_text())["options"]["policy"] == "expert"
    printed = capsys.readouterr()
    assert "long_horizon" in printed.out and "built-in expert policy" in printed.err


def test_injected_failures_are_recorded_and_recovered(tmp_path):
    out = tmp_path / "inject"
    assert agent_run("--episodes", "50", "--inject-failures", "0.3", "--out", str(out)) == 0
    s = summary(out)
    assert s["success_rate"] >= 0.90
    assert s["injected_failures"] > 0 and s["failed_actions"] > 0
    assert s["recovered_episodes"] > 0 and s["error_persistence"]["recovery_rate"] > 50
    steps = read_jsonl(out / "steps.jsonl")
    injected = [st for st in steps if st["injected"]]
    assert {st["injected"]["kind"] for st in injected} >= {"wrong_object", "missing_prerequisite"}
    # marked on the step that ran the replacement, once per injection
    assert all(st["action_name"] == st["injected"]["replacement"] for st in injected)
    assert len(injected) == s["injected_failures"]
    failed = [st for st in steps if st["success"] is False]
    assert failed and all(st["feedback"].startswith("Last action is invalid.") for st in failed)


def test_random_policy_rarely_succeeds(tmp_path):
    out = tmp_path / "random"
    assert agent_run("--episodes", "50", "--policy", "random", "--out", str(out)) == 0
    assert summary(out)["success_rate"] < 0.20


def test_replay_policy(tmp_path):
    trajectories = {
        "base/0": [
            "navigate to the sofa",
            "pick up the mug",
            "pick up the wrench",
            "navigate to the left counter in the kitchen",
            "place at the left counter in the kitchen",
        ]
    }
    path = tmp_path / "replay.json"
    path.write_text(json.dumps(trajectories))
    out = tmp_path / "replay"
    assert (
        agent_run(
            "--episodes", "1", "--split", "base", "--policy", f"replay:{path}", "--out", str(out)
        )
        == 0
    )
    steps = read_jsonl(out / "steps.jsonl")
    assert [s["action_name"] for s in steps] == trajectories["base/0"]
    assert [s["success"] for s in steps] == [True, False, True, True, True]
    assert read_jsonl(out / "episodes.jsonl")[0]["success"] is True


def test_unknown_names_list_the_registered_ones(tmp_path, capsys):
    assert agent_run("--env", "habitta", "--out", str(tmp_path / "a")) == 2
    err = capsys.readouterr().err
    assert "Did you mean 'habitat'" in err and "EB-Habitat-v0" in err
    assert agent_run("--policy", "gpt", "--out", str(tmp_path / "b")) == 2
    err = capsys.readouterr().err
    assert "unknown policy 'gpt'" in err and "expert" in err and "replay:FILE" in err
    assert agent_run("--split", "nope", "--out", str(tmp_path / "c")) == 2
    assert "unknown split" in capsys.readouterr().err


def test_refuses_to_overwrite_and_resume_checks_options(tmp_path, capsys):
    out = tmp_path / "run"
    assert agent_run("--episodes", "3", "--out", str(out)) == 0
    assert agent_run("--episodes", "3", "--out", str(out)) == 2
    assert "--resume" in capsys.readouterr().err
    assert agent_run("--episodes", "3", "--out", str(out), "--resume", "--policy", "random") == 2
    assert "options differ" in capsys.readouterr().err


def test_resume_after_a_crash_mid_write(tmp_path):
    out = tmp_path / "run"
    assert agent_run("--episodes", "12", "--out", str(out)) == 0
    episodes = (out / "episodes.jsonl").read_text().splitlines(keepends=True)
    # Simulate a crash: 5 complete lines, a torn 6th, and step lines of unfinished episodes.
    (out / "episodes.jsonl").write_text("".join(episodes[:5]) + episodes[5][:40])
    assert agent_run("--episodes", "12", "--out", str(out), "--resume") == 0
    ids = [e["episode_id"] for e in read_jsonl(out / "episodes.jsonl")]
    assert len(ids) == 12 and len(set(ids)) == 12
    steps = read_jsonl(out / "steps.jsonl")
    per_episode = {}
    for s in steps:
        if not s.get("unfinished"):
            per_episode.setdefault(s["episode_id"], []).append(s["env_step"])
    for env_steps in per_episode.values():
        done = [x for x in env_steps if x is not None]
        assert done == list(range(len(done)))  # no duplicated step lines
    # The steps of the 7 episodes whose lines were lost are kept, marked unfinished (attempt 1);
    # their reruns are attempt 2.
    orphans = {s["episode_id"] for s in steps if s.get("unfinished")}
    assert len(orphans) == 7 and all(s["attempt"] == 1 for s in steps if s.get("unfinished"))
    rerun = [e for e in read_jsonl(out / "episodes.jsonl") if e["episode_id"] in orphans]
    assert {e["attempt"] for e in rerun} == {2}
    assert summary(out)["episodes"] == 12


@pytest.mark.slow
def test_resume_after_killing_a_real_run(tmp_path):
    out = tmp_path / "killed"
    with FakeOpenAIServer(delay=0.02) as srv:
        cmd = [
            sys.executable,
            "-c",
            "import sys; from agent_runtime.cli import run_main; sys.exit(run_main())",
            "--episodes",
            "8",
            "--split",
            "base",
            "--policy",
            "openai",
            "--model",
            "fake",
            "--base-url",
            srv.base_url,
            "--concurrency",
            "2",
            "--out",
            str(out),
            "--no-progress",
        ]
        proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.time() + 60
        lines = 0
        while time.time() < deadline:
            path = out / "episodes.jsonl"
            lines = len(path.read_text().splitlines()) if path.exists() else 0
            if lines >= 2:
                break
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        assert 2 <= lines < 8
        resumed = subprocess.run(
            [*cmd, "--resume"], cwd=REPO, capture_output=True, text=True, timeout=120
        )
    assert resumed.returncode == 0, resumed.stderr
    assert "already finished" in resumed.stderr
    ids = [e["episode_id"] for e in read_jsonl(out / "episodes.jsonl")]
    assert sorted(ids) == sorted(f"base/{i}" for i in range(8))


def test_harness_exact_by_default_and_repairs_on_request(tmp_path, capsys):
    plan = json.dumps(
        {"executable_plan": [{"action_id": 12, "action_name": "navigate to the sofa"}]}
    )
    fenced = "```json\n" + plan + "\n```"
    with FakeOpenAIServer(reply=lambda body: fenced) as srv:
        common = ["--episodes", "1", "--split", "base", "--policy", "openai", "--model", "m"]
        common += ["--base-url", srv.base_url, "--no-report"]
        assert agent_run(*common, "--out", str(tmp_path / "strict")) == 0
        strict = summary(tmp_path / "strict")
        printed = capsys.readouterr().out
        assert agent_run(*common, "--repair", "--out", str(tmp_path / "repair")) == 0
        repaired = summary(tmp_path / "repair")
        printed_repair = capsys.readouterr().out
    # the harness's json.loads rejects every fenced reply: ten invalid outputs end the episode
    assert strict["invalid_outputs"] == 10 and strict["repair_rescues"] == 10
    assert strict["decoding"]["repair"] is False and strict["task_progress"] == 0.0
    assert "10 unusable outputs would run with --repair" in printed
    assert repaired["invalid_outputs"] == 0 and repaired["repair_rescues"] > 0
    assert "outputs ran thanks to a repair" in printed_repair
    config = json.loads((tmp_path / "strict" / "config.json").read_text())["options"]
    assert config["repair"] is False and config["model"] == "m"
    assert config["harness_model"] is None  # the harness believes it talks to --model


def test_env_options_reach_the_simulator(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["--env", "alfred", "--episodes", "2", "--no-report", "--out", str(out)]
    assert agent_run(*args, "--env-option", "physics_messages=true") == 0
    assert json.loads((out / "config.json").read_text())["options"]["env_option"] == [
        "physics_messages=true"
    ]
    assert agent_run(*args[:-1], str(tmp_path / "bad"), "--env-option", "novalue") == 2
    assert "KEY=VALUE" in capsys.readouterr().err
    assert agent_run(*args[:-1], str(tmp_path / "bad2"), "--env-option", "physics=1") == 2
    assert "physics_messages" in capsys.readouterr().err  # the options it does take
