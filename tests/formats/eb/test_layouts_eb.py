"""EmbodiedBench's result layout, both ways (agent_runtime.formats.eb.layout).

Harness facts used here, from EmbodiedBench/EmbodiedBench (EV = embodiedbench/evaluator):
- EV/eb_habitat_evaluator.py and EV/eb_alfred_evaluator.py, `evaluate_main`: the log folder is
  `running/eb_<env>/<model.split('/')[-1]>_<exp>/<eval_set>` (EBHabEnv/EBAlfEnv `log_path`);
  after the set, `average_json_values(<log_path>/results, output_file='summary.json')` and
  `config.txt` = `str(self.config)`;
- `save_episode_metric`: `results/episode_<i>_final_res.json`, json.dump(ensure_ascii=False);
- `evaluate`'s "# evaluation metrics" block: the keys and how each value is computed;
- EBHabEnv.step: `info['episode_elapsed_seconds'] = time.time() - start,` (a 1-tuple),
  `task_success = predicate_task_success` (a bool); EBAlfEnv.step: `float(...)` values;
- `save_episode_log`: `episode_<i>_step_<n>.json`, one json.dump per line.
`average_json_values` (EV/summarize_result.py) is not in the public index under EmbodiedBench's
own name; its body is read from the copies of that file in forks of the repository
(video-fm/EmbodiedBench, AU-LFX/SemMemory, zjunlp/WorldMind; yananchen1989/EmbodiedBench keeps
an older `selected_key='task_progress'` default).
"""

from __future__ import annotations

import asyncio
import glob
import json
import math
import os
from pathlib import Path

import pytest

from agent_runtime.cli.report import main as report_main
from agent_runtime.errors import ConfigError
from agent_runtime.formats.eb.episode import EpisodeConfig
from agent_runtime.formats.eb.layout_read import read_eb
from agent_runtime.layouts import check_export, detect_layout, export_run, load_runs
from agent_runtime.policies.base import Generation, GenerationRequest
from agent_runtime.report import OUTCOMES, TAXONOMY, load_run, render_tables
from agent_runtime.runner import RunConfig, run_episodes
from tests.conftest import read_jsonl
from tests.fakes.scripted import plan_json


def harness_average_json_values(json_dir: str, output_file: str, selected_key=None) -> dict:
    """EV/summarize_result.py::average_json_values, re-written here from reading it: glob
    `*.json` in json_dir and one and two levels below; per file, per key: skip when a key is
    selected and this is not it, skip `str` values, unwrap a one-element list, then add the value
    to that key's sum and count; the result is sum / count per key, dumped with indent=4 into
    json_dir/output_file. The evaluator calls it before summary.json exists; the later copies
    skip `output_file`, which is done here too so a second call sees the same files."""
    sums: dict = {}
    counts: dict = {}
    files = (
        glob.glob(os.path.join(json_dir, "*.json"))
        + glob.glob(os.path.join(json_dir, "*", "*.json"))
        + glob.glob(os.path.join(json_dir, "*", "*", "*.json"))
    )
    for name in files:
        if output_file in name:
            continue
        with open(name) as f:
            data = json.load(f)
        for key, value in data.items():
            if selected_key is not None and key != selected_key:
                continue
            if type(value) is str:
                continue
            if isinstance(value, list) and len(value) == 1:
                value = value[0]
            if key not in sums:
                sums[key] = 0.0
                counts[key] = 0
            sums[key] += value
            counts[key] += 1
    return {key: sums[key] / counts[key] for key in sums}


# -- a run with the episode endings that matter ---------------------------------------------------
def _quirky(request: GenerationRequest) -> Generation:
    """Per episode: 10 unusable outputs; one good action then an empty plan; an empty plan
    first; a failed action then the expert; otherwise the expert's plan."""
    ctx = request.context
    assert ctx is not None and ctx.expert is not None
    split, _, index = ctx.episode_id.partition("/")
    if (split, index) == ("base", "0"):
        return Generation("this is not JSON")
    if (split, index) == ("common_sense", "0"):
        return Generation(plan_json(*ctx.expert()[:1]) if ctx.planner_step == 0 else plan_json())
    if (split, index) == ("complex_instruction", "0"):
        return Generation(plan_json())
    if (split, index) == ("base", "1") and ctx.planner_step == 0:
        return Generation(plan_json(len(ctx.actions) - 1))  # most likely fails, then replans
    return Generation(plan_json(*ctx.expert()))


class _Quirky:
    name = "quirky"

    async def generate(self, request: GenerationRequest) -> Generation:
        return _quirky(request)

    async def aclose(self) -> None:
        return None


def make_run(out: Path, env: str, family: str, splits: tuple[str, ...]) -> Path:
    ids = [f"{s}/{i}" for s in splits for i in range(2)]
    config = RunConfig(
        env=env,
        episode_ids=ids,
        out_dir=out,
        episode=EpisodeConfig(prompt_family=family),
        concurrency=2,
        description={"env": env, "policy": "quirky", "model": "org/Quirky-7B"},
    )
    asyncio.run(run_episodes(config, _Quirky()))
    return out


SPLITS_HAB = ("base", "common_sense", "complex_instruction")


@pytest.fixture(scope="module")
def habitat_run(tmp_path_factory) -> Path:
    return make_run(
        tmp_path_factory.mktemp("hab") / "run", "EB-Habitat-v0", "eb_habitat", SPLITS_HAB
    )


@pytest.fixture(scope="module")
def alfred_run(tmp_path_factory) -> Path:
    return make_run(tmp_path_factory.mktemp("alf") / "run", "EB-Alfred-v0", "eb_alfred", SPLITS_HAB)


def _episodes(run: Path) -> dict[str, dict]:
    return {e["episode_id"]: e for e in read_jsonl(run / "episodes.jsonl")}


# -- export -------------------------------------------------------------------------------------
def test_export_writes_the_evaluators_layout(habitat_run, tmp_path):
    exp_dir = export_run(habitat_run, "eb", into=tmp_path, exp="vlm_10shots")
    assert exp_dir == tmp_path / "running" / "eb_habitat" / "Quirky-7B_vlm_10shots"
    assert sorted(p.name for p in exp_dir.iterdir()) == sorted(SPLITS_HAB)
    base = exp_dir / "base"
    assert sorted(p.name for p in (base / "results").iterdir()) == [
        "episode_1_final_res.json",
        "episode_2_final_res.json",
        "summary.json",
    ]
    res = json.loads((base / "results" / "episode_2_final_res.json").read_text())
    assert list(res) == [
        "reward",
        "num_invalid_actions",
        "empty_plan",
        "instruction",
        "task_success",
        "task_progress",
        "subgoal_reward",
        "num_steps",
        "planner_steps",
        "planner_output_error",
        "num_invalid_action_ratio",
        "episode_elapsed_seconds",
    ]
    ours = _episodes(habitat_run)["base/1"]
    assert res["task_success"] is ours["success"]  # Habitat's predicate_task_success is a bool
    assert isinstance(res["episode_elapsed_seconds"], list)  # the env's 1-tuple
    assert res["num_steps"] == ours["num_steps"] and res["planner_steps"] == ours["planner_steps"]
    config = (base / "config.txt").read_text()
    assert config.startswith("{'model_name': 'Quirky-7B'") and "'exp_name': 'vlm_10shots'" in config
    log = next(base.glob("episode_2_step_*.json"))
    assert log.name == f"episode_2_step_{ours['num_steps']}.json"
    lines = read_jsonl(log)
    assert [x["last_action_success"] for x in lines if x["action_id"] not in (-1, -2)] == [
        float(o) for o in ours["action_outcomes"]
    ]
    assert all(x["reasoning"].startswith("{") for x in lines)  # the planner's raw output


def test_episode_endings_get_the_evaluators_values(habitat_run, tmp_path):
    exp_dir = export_run(habitat_run, "eb", into=tmp_path)
    assert exp_dir.name == "Quirky-7B"  # no exp: `<model>/<eval_set>`
    eps = _episodes(habitat_run)

    def res(split: str, i: int) -> dict:
        return json.loads((exp_dir / split / "results" / f"episode_{i}_final_res.json").read_text())

    # Ten unusable outputs: the evaluator's stand-in info -> 0 / 0 / 0, a float elapsed time.
    limit = res("base", 1)
    assert eps["base/0"]["stop_reason"] == "invalid_limit"
    assert limit["task_success"] == 0 and limit["task_progress"] == 0
    assert limit["subgoal_reward"] == 0 and limit["num_steps"] == 0
    assert limit["num_invalid_action_ratio"] == 0 and isinstance(
        limit["num_invalid_action_ratio"], int
    )
    assert limit["reward"] == -1.0 and isinstance(limit["episode_elapsed_seconds"], float)
    lines = read_jsonl(next((exp_dir / "base").glob("episode_1_step_*.json")))
    assert len(lines) == 10 and {x["action_description"] for x in lines} == {"invalid action"}
    # One action, then an empty plan: task_progress drops to the stand-in 0.
    empty = res("common_sense", 1)
    assert eps["common_sense/0"]["stop_reason"] == "empty_plan" and empty["empty_plan"] == 1
    assert empty["task_progress"] == 0 == eps["common_sense/0"]["task_progress"]
    assert eps["common_sense/0"]["progress_at_end"] > 0  # ours, beside the harness figure
    # An empty plan first: no rewards at all, so np.mean([]) is NaN.
    first = res("complex_instruction", 1)
    assert math.isnan(first["reward"]) and first["num_steps"] == 0


def test_average_json_values_as_the_harness_has_it_gives_our_summary(habitat_run, tmp_path):
    exp_dir = export_run(habitat_run, "eb", into=tmp_path)
    ours = json.loads((habitat_run / "summary.json").read_text())
    eps = list(_episodes(habitat_run).values())
    steps = read_jsonl(habitat_run / "steps.jsonl")  # in order: the last line per episode wins
    for split in SPLITS_HAB:
        results = exp_dir / split / "results"
        harness = harness_average_json_values(str(results), "summary.json")
        written = json.loads((results / "summary.json").read_text())
        assert set(harness) == set(written)
        for key, value in harness.items():
            assert written[key] == pytest.approx(value, nan_ok=True)
        mine = [e for e in eps if e["split"] == split]
        assert harness["task_success"] == pytest.approx(ours["splits"][split]["success_rate"])
        assert harness["num_steps"] == pytest.approx(sum(e["num_steps"] for e in mine) / 2)
        assert harness["planner_steps"] == pytest.approx(sum(e["planner_steps"] for e in mine) / 2)
        assert harness["empty_plan"] == pytest.approx(sum(e["empty_plan"] for e in mine) / 2)
        assert harness["planner_output_error"] == pytest.approx(
            sum(e["planner_output_error"] for e in mine) / 2
        )
        # task_progress is ours, except that an episode ending in the evaluator's planner
        # branch (its last record an empty plan or an unusable output) counts 0 there.
        last = {e["episode_id"]: e["status"] for e in steps}
        quirk = [
            0.0 if last[e["episode_id"]] in ("empty_plan", "invalid_output") else e["task_progress"]
            for e in mine
        ]
        assert harness["task_progress"] == pytest.approx(sum(quirk) / 2)
        if quirk == [e["task_progress"] for e in mine]:
            assert harness["task_progress"] == pytest.approx(ours["splits"][split]["task_progress"])
    # The older default (selected_key='task_progress') keeps only that key.
    only = harness_average_json_values(str(exp_dir / "base" / "results"), "x.json", "task_progress")
    assert list(only) == ["task_progress"]


def test_alfred_export_uses_the_alfred_keys(alfred_run, tmp_path):
    exp_dir = export_run(alfred_run, "eb", into=tmp_path, model="Qwen/Qwen2.5-VL-7B-Instruct")
    assert exp_dir == tmp_path / "running" / "eb_alfred" / "Qwen2.5-VL-7B-Instruct"
    res = json.loads((exp_dir / "base" / "results" / "episode_2_final_res.json").read_text())
    assert "subgoal_reward" not in res and isinstance(res["task_success"], float)
    assert isinstance(res["episode_elapsed_seconds"], float)
    line = read_jsonl(next((exp_dir / "base").glob("episode_2_step_*.json")))[0]
    assert list(line) == [
        "task_success",
        "task_progress",
        "instruction",
        "env_step",
        "env_feedback",
        "episode_elapsed_seconds",
        "last_action_success",
        "action_id",
        "action_description",
        "reasoning",
    ]


# -- read back ----------------------------------------------------------------------------------
def test_an_exported_run_reads_back_with_the_same_figures(habitat_run, tmp_path):
    export_run(habitat_run, "eb", into=tmp_path, exp="x")
    assert detect_layout(tmp_path) == "eb"
    (run,) = load_runs(tmp_path / "running")
    ours = load_run(habitat_run)
    assert run.source == "embodiedbench" and run.config["env"] == "EB-Habitat-v0"
    assert not run.unavailable
    by_id = {e.episode_id: e for e in run.episodes}
    for e in ours.episodes:
        back = by_id[e.episode_id]
        assert back.split == e.split and back.success == e.success
        assert back.action_outcomes == e.action_outcomes
        assert back.num_steps == e.num_steps and back.planner_steps == e.planner_steps
        assert back.failed_actions == e.failed_actions
    assert by_id["base/0"].stop_reason == "invalid_limit"
    assert by_id["common_sense/0"].stop_reason == "empty_plan"
    tables = render_tables([ours, run])
    t6 = tables.split("Error persistence")[1].split("Failure modes")[0]
    total = next(line for line in t6.splitlines() if line.startswith("Total Errors"))
    assert len(set(total.split()[2:])) == 1  # both columns alike
    assert "Termination Errors" in tables


def harness_episode(task_success, progress, steps, planner_steps, invalid, instruction, habitat):
    """An `episode_info` dict as EV/eb_*_evaluator.py::evaluate builds it."""
    info = {"reward": -0.25, "num_invalid_actions": invalid, "empty_plan": 0}
    info["instruction"] = instruction
    info["task_success"] = task_success
    info["task_progress"] = progress
    if habitat:
        info["subgoal_reward"] = 0.0
    info["num_steps"] = steps
    info["planner_steps"] = planner_steps
    info["planner_output_error"] = 0
    info["num_invalid_action_ratio"] = invalid / steps if steps > 0 else 0
    info["episode_elapsed_seconds"] = [12.5] if habitat else 12.5
    return info


def write_harness_folder(root: Path, with_logs: bool = True) -> Path:
    """A `running/eb_habitat/gpt-4o-mini_vlm_10shots_imgsize600/base` folder as the harness
    writes it (two episodes, the second ending on the 10-invalid limit via the env)."""
    set_dir = root / "running" / "eb_habitat" / "gpt-4o-mini_vlm_10shots_imgsize600" / "base"
    results = set_dir / "results"
    results.mkdir(parents=True)
    eps = [
        harness_episode(True, 1.0, 2, 1, 0, "Move the apple to the sofa", True),
        harness_episode(False, 0.5, 12, 3, 10, "Put the bowl in the sink", True),
    ]
    for i, info in enumerate(eps, 1):
        (results / f"episode_{i}_final_res.json").write_text(json.dumps(info, ensure_ascii=False))
    if with_logs:
        raw = json.dumps({"executable_plan": [{"action_id": 3, "action_name": "x"}]})
        ok = {
            "was_prev_action_invalid": False,
            "predicate_task_success": False,
            "task_progress": 0.5,
            "env_feedback": "Last action executed successfully.",
            "episode_elapsed_seconds": [1.0],
            "action_id": 3,
            "action_description": "navigate to the sofa",
            "reasoning": raw,
            "instruction": "Move the apple to the sofa",
            "last_action_success": 1.0,
        }
        ep1 = [
            ok | {"env_step": 1, "task_success": False},
            ok | {"env_step": 2, "task_success": True, "predicate_task_success": True},
        ]
        bad = ok | {
            "was_prev_action_invalid": True,
            "env_feedback": "Last action is invalid. Robot cannot pick any object that is not "
            "near the robot. Navigate to other place to find the object.",
            "action_id": 40,
            "action_description": "pick up the bowl",
            "last_action_success": 0.0,
            "task_success": False,
        }
        invalid = {
            "last_action_success": 0.0,
            "action_id": -1,
            "action_description": "invalid action",
            "reasoning": "not json",
        }
        ep2 = [ok | {"env_step": 1, "task_success": False}, invalid]
        ep2 += [bad | {"env_step": k} for k in range(2, 13)]
        for i, lines in ((1, ep1), (2, ep2)):
            n = sum(1 for x in lines if x["action_id"] >= 0)
            with open(set_dir / f"episode_{i}_step_{n}.json", "w", encoding="utf-8") as f:
                for item in lines:
                    json.dump(item, f, ensure_ascii=False)
                    f.write("\n")
    summary = harness_average_json_values(str(results), "summary.json")
    (results / "summary.json").write_text(json.dumps(summary, indent=4))
    config = {"model_name": "gpt-4o-mini", "n_shots": 10, "exp_name": "vlm_10shots_imgsize600"}
    (set_dir / "config.txt").write_text(str(config))
    return root / "running"


def test_a_harness_folder_is_read_with_its_step_logs(tmp_path):
    root = write_harness_folder(tmp_path)
    (run,) = read_eb(root / "eb_habitat")
    assert run.label == "gpt-4o-mini_vlm_10shots_imgsize600" and run.source == "embodiedbench"
    assert run.config["harness_config"]["base"]["n_shots"] == 10
    assert run.config["harness_summary"]["base"]["task_success"] == 0.5
    one, two = sorted(run.episodes, key=lambda e: e.episode_id)
    assert (one.episode_id, one.success, one.action_outcomes) == ("base/0", True, [True, True])
    assert one.episode_elapsed_seconds == 12.5
    assert two.action_outcomes == [True] + [False] * 11 and two.failed_actions == 11
    assert two.stop_reason == "invalid_limit"
    invalid = [s for s in run.steps if s["status"] == "invalid_output"]
    assert len(invalid) == 1 and invalid[0]["env_step"] is None
    t8 = render_tables([run]).split("Failure modes")[1]
    assert "Missing Prerequisites" in t8 and "n/a" not in t8


def test_without_step_logs_the_outcome_figures_are_na_and_say_why(tmp_path):
    root = write_harness_folder(tmp_path, with_logs=False)
    (run,) = load_runs(root)
    assert OUTCOMES in run.unavailable and TAXONOMY in run.unavailable
    text = render_tables([run])
    t6 = text.split("Error persistence")[1].split("Failure modes")[0]
    rows = [line for line in t6.splitlines()[3:] if line.strip()]
    assert len(rows) == 9 and all(line.split()[-1] == "n/a" for line in rows)
    assert "50.0 (2)" in text  # success per split is still there
    assert "no episode_<i>_step_<n>.json step log" in text


def test_agent_report_prints_a_harness_folder_beside_our_run(habitat_run, tmp_path, capsys):
    root = write_harness_folder(tmp_path / "eb")
    html = tmp_path / "cmp.html"
    assert report_main([str(habitat_run), str(root), "--out", str(html)]) == 0
    printed = capsys.readouterr().out
    header = next(line for line in printed.splitlines() if line.startswith("split"))
    assert "run" in header and "eb:gpt-4o-mini_vlm_10shots_imgsize600" in header
    assert "Error persistence (INFUSER Table 6)" in printed and "Notes" in printed
    assert "embodiedbench" in html.read_text()


def test_agent_report_export_eb(habitat_run, tmp_path, capsys):
    into = tmp_path / "out"
    argv = [str(habitat_run), "--export", "eb", "--into", str(into), "--exp", "e1"]
    assert report_main(argv) == 0
    assert "exported (eb)" in capsys.readouterr().out
    assert (into / "running/eb_habitat/Quirky-7B_e1/base/results/summary.json").exists()
    assert report_main(argv) == 2  # the target holds results already
    assert "already holds" in capsys.readouterr().err
    stale = into / "running/eb_habitat/Quirky-7B_e1/base/results/episode_99_final_res.json"
    stale.write_text("{}")
    assert report_main([*argv, "--overwrite"]) == 0
    assert not stale.exists()  # replaced, so a stale file is not averaged in
    assert report_main([str(habitat_run), "--export", "vab"]) == 2
    assert "use --export eb" in capsys.readouterr().err


def test_check_export_pairs_layouts_with_benchmarks():
    check_export("habitat", "eb")
    check_export("EB-Alfred-Real-v0", "eb")
    check_export("omnigibson", "vab")
    check_export("minecraft-real", "vab")
    with pytest.raises(ConfigError, match="use --export vab"):
        check_export("minecraft", "eb")
    with pytest.raises(ConfigError, match="unknown layout"):
        check_export("habitat", "csv")
