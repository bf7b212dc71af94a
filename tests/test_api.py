"""The Python API, episode selection, repeats, versioned run records, logs (issue #17)."""

from __future__ import annotations

import asyncio
import hashlib
import importlib.metadata
import json
import subprocess
import sys

import pytest

import agent_runtime as ar
from agent_runtime.cli import run_main
from agent_runtime.errors import ConfigError, ResultsError
from tests.conftest import REPO, read_jsonl

# The public API. Adding a name is a decision; this test makes it a visible one.
PUBLIC = {
    "ActionSpace", "AgentRuntimeError", "BackendAuthError", "BackendError", "BackendTimeout",
    "ConfigError", "EBPromptBuilder", "EpisodeConfig", "EpisodeRecord", "EpisodeResult",
    "Generation", "GenerationRequest", "HistoryEntry", "MissingDependency", "ParseResult",
    "PlanParseError", "Policy", "PolicyContext", "PromptCommandOptions", "PromptOptions",
    "ResultsError", "RunConfig", "RunOptions", "RunOutcome", "RunResult", "ServeOptions",
    "StepRecord", "SynthOptions", "TrainOptions", "__version__", "aevaluate", "constrained_plan_schema",
    "embodied_planning_schema", "evaluate", "make_env", "make_policy", "parse_plan",
    "resolve_env", "run_episode", "run_episodes",
}  # fmt: skip


def test_public_names_are_guarded():
    assert set(ar.__all__) == PUBLIC
    for name in ar.__all__:
        assert getattr(ar, name) is not None, name


def test_the_version_comes_from_the_package_metadata():
    assert ar.__version__ == importlib.metadata.version("infuser-runtime")
    from server import create_app

    assert create_app().version == ar.__version__


def test_the_readme_one_liner():
    code = (
        "import agent_runtime as ar; "
        "print(ar.evaluate(env='habitat', policy='expert', episodes=5).success_rate)"
    )
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "1.0"


def test_evaluate_returns_records_and_writes_the_cli_files_when_given_out(tmp_path):
    result = ar.evaluate(
        env="habitat", policy="random", episodes=4, out=tmp_path / "r", seed=3, split="base"
    )
    assert isinstance(result, ar.RunResult) and result.complete
    assert [e.split for e in result.episodes] == ["base"] * 4
    assert result.success_rate == result.summary["success_rate"] == 0.0
    for name in ("config.json", "episodes.jsonl", "steps.jsonl", "summary.json"):
        assert (tmp_path / "r" / name).exists(), name
    assert json.loads((tmp_path / "r" / "config.json").read_text())["options"]["seed"] == 3
    again = ar.evaluate(env="habitat", policy="random", episodes=4, seed=3, split="base")
    assert again.out is None
    assert [e.num_steps for e in sorted(again.episodes, key=lambda e: e.episode_id)] == [
        e.num_steps for e in sorted(result.episodes, key=lambda e: e.episode_id)
    ]


def test_aevaluate_takes_a_policy_object_and_evaluate_refuses_a_running_loop():
    from agent_runtime.policies.random_policy import RandomPolicy

    async def go():
        with pytest.raises(ConfigError, match="await aevaluate"):
            ar.evaluate(env="habitat", episodes=1)
        return await ar.aevaluate(env="alfred", policy=RandomPolicy(), episodes=2)

    result = asyncio.run(go())
    assert len(result.episodes) == 2 and result.episodes[0].policy == "random"


def test_evaluate_validates_its_options():
    with pytest.raises(ConfigError, match="--inject-failures"):
        ar.evaluate(env="habitat", inject_failures=2.0)
    with pytest.raises(ConfigError, match="choose the episodes one way"):
        ar.evaluate(env="habitat", episodes=3, limit="0-2")


def test_episode_ids_run_exactly_those(tmp_path):
    out = tmp_path / "two"
    assert run_main(["--episode-id", "base/3", "--episode-id", "spatial_relationship/7",
                     "--out", str(out), "--no-progress", "--no-report"]) == 0  # fmt: skip
    ids = sorted(e["episode_id"] for e in read_jsonl(out / "episodes.jsonl"))
    assert ids == ["base/3", "spatial_relationship/7"]


def test_limit_selects_a_range_of_the_envs_ordering():
    from agent_runtime.options import RunOptions

    o = RunOptions(env="habitat", limit="6-8")
    assert o.selected_ids() == ["base/1", "common_sense/1", "complex_instruction/1"]
    assert RunOptions(env="alfred", split="spatial", limit="48-49").selected_ids() == [
        "spatial/48",
        "spatial/49",
    ]
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match="has episodes 0..299"):
        RunOptions(env="alfred", limit="290-300")
    with pytest.raises(ValidationError, match="0..49 per split"):
        RunOptions(env="habitat", episode_id=["base/50"])


def test_bad_selection_flags_are_one_line(capsys):
    assert run_main(["--episodes", "3", "--limit", "0-2"]) == 2
    assert "choose the episodes one way" in capsys.readouterr().err
    assert run_main(["--limit", "5-2"]) == 2
    assert "--limit: expected A-B" in capsys.readouterr().err


def test_epochs_repeat_each_episode_with_its_own_seed_and_give_intervals(tmp_path, capsys):
    out = tmp_path / "ep"
    args = ["--env", "habitat", "--episodes", "6", "--policy", "random", "--out", str(out),
            "--no-progress", "--no-report"]  # fmt: skip
    assert run_main([*args, "--epochs", "2"]) == 0
    assert run_main([*args[:4], *args[6:], "--policy", "random", "--resume", "--epochs", "3"]) == 0
    printed = capsys.readouterr().out
    records = read_jsonl(out / "episodes.jsonl")
    keys = [(r["episode_id"], r["epoch"]) for r in records]
    assert len(keys) == 18 == len(set(keys))
    # different seeds: the random policy's plans differ between repeats of an episode
    steps = [s for s in read_jsonl(out / "steps.jsonl") if s["episode_id"] == "base/0"]
    by_epoch = {k: [s["action_id"] for s in steps if s["epoch"] == k] for k in range(3)}
    assert by_epoch[0] != by_epoch[1] or by_epoch[1] != by_epoch[2]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["epochs"] == 3 and summary["episodes"] == 18
    for split in summary["splits"].values():
        ci = split["success_interval"]
        assert ci["low"] <= ci["mean"] <= ci["high"] and ci["episodes"] == 1
    assert "success 95% CI" in printed and "runs (3 epochs)" in printed


def test_bootstrap_interval_resamples_episodes_not_repeats():
    from agent_runtime.metrics import bootstrap_interval

    def rec(i, epoch, success):
        return ar.EpisodeRecord(
            episode_id=f"base/{i}", split="base", instruction="", success=success,
            task_success=float(success), task_progress=0.0, num_steps=1, planner_steps=1,
            planner_output_error=0, num_invalid_actions=0, num_invalid_action_ratio=0.0,
            empty_plan=0, reward=0.0, subgoal_reward=0.0, stop_reason="x",
            episode_elapsed_seconds=0.0, epoch=epoch,
        )  # fmt: skip

    half = [rec(i, 0, i % 2 == 0) for i in range(40)]
    ci = bootstrap_interval(half)
    assert ci["mean"] == 0.5 and 0.3 < ci["low"] < 0.5 < ci["high"] < 0.7
    # ten identical repeats of the same 40 episodes: the same interval, not a narrower one
    repeated = [rec(i, k, i % 2 == 0) for k in range(10) for i in range(40)]
    assert bootstrap_interval(repeated) == {**ci, "runs": 400}


def test_run_records_say_where_they_came_from(tmp_path):
    out = tmp_path / "v"
    assert run_main(["--episodes", "2", "--out", str(out), "--no-progress", "--no-report"]) == 0
    config = json.loads((out / "config.json").read_text())
    summary = json.loads((out / "summary.json").read_text())
    assert config["schema_version"] == 1 and summary["schema_version"] == 1
    run = summary["run"]
    assert run["package_version"] == importlib.metadata.version("infuser-runtime")
    assert run["started_at"] <= run["finished_at"] and run["python"] == sys.version.split()[0]
    assert "gymnasium" in run["libraries"] and run["host"]
    if (REPO / ".git").exists():
        assert len(run["git"]["commit"]) == 40
    prompt = REPO / "prompts" / "eb_habitat" / "system_prompt.txt"
    digest = hashlib.sha256(prompt.read_bytes()).hexdigest()
    assert run["prompt_hashes"]["eb_habitat/system_prompt.txt"] == digest
    assert "eb/generation_guide.json" in run["prompt_hashes"]  # the generic schema's source


def test_reports_refuse_a_newer_schema_and_read_older_runs(tmp_path):
    from agent_runtime.report import load_run

    out = tmp_path / "v"
    assert run_main(["--episodes", "2", "--out", str(out), "--no-progress", "--no-report"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    (out / "summary.json").write_text(json.dumps({**summary, "schema_version": 99}))
    with pytest.raises(ResultsError, match="newer infuser-runtime.*schema_version 99"):
        load_run(out)
    # a run from before records were versioned: flat config.json, no schema_version
    (out / "summary.json").write_text(json.dumps({k: v for k, v in summary.items()
                                                  if k != "schema_version"}))  # fmt: skip
    (out / "config.json").write_text(json.dumps({"env": "EB-Habitat-v0", "policy": "expert"}))
    run = load_run(out)
    assert run.config["env"] == "EB-Habitat-v0" and len(run.episodes) == 2


def test_agent_run_exports_the_harness_layouts(tmp_path):
    out = tmp_path / "x"
    args = ["--episodes", "3", "--out", str(out), "--no-progress", "--no-report"]
    assert run_main([*args, "--export", "eb", "--export-exp", "t"]) == 0
    assert list((out / "running" / "eb_habitat").glob("*_t/*/results/episode_1_final_res.json"))
    vab = tmp_path / "m"
    assert run_main(["--env", "minecraft", "--episodes", "2", "--out", str(vab),
                     "--no-progress", "--no-report", "--export", "vab"]) == 0  # fmt: skip
    assert list((vab / "outputs").glob("*/minecraft/overall.json"))
    assert run_main(["--env", "minecraft", "--episodes", "1", "--export", "eb",
                     "--out", str(tmp_path / "bad")]) == 2  # fmt: skip


def test_log_json_lines(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-c", "import sys; from agent_runtime.cli import run_main; "
         "sys.exit(run_main(sys.argv[1:]))", "--env", "habitat-real", "--episodes", "1",
         "--out", str(tmp_path / "r"), "--log-json", "--no-report"],
        cwd=REPO, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 1  # the real simulator is not installed: the episode errors
    logged = [json.loads(line) for line in proc.stderr.splitlines() if line.startswith("{")]
    assert logged and logged[0]["level"] == "warning" and "embodiedbench" in logged[0]["message"]
    assert "\r" not in proc.stderr  # no progress bar when stderr is not a terminal
