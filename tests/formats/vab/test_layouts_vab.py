"""VisualAgentBench's output layout, both ways (agent_runtime.formats.vab.layout).

Harness facts used here (VAB = THUDM/VisualAgentBench; AB = THUDM/AgentBench, whose
src/assigner.py, src/client/task.py and src/typings VAB's framework is; VAB's copies are not in
the public index):
- AB src/assigner.py::finish_callback: a runs.jsonl line is
  `json.dumps({"index": index, **result.dict(), "time": {"timestamp": ms, "str": ...}})`;
  `record_completion` writes overall.json with `json.dumps(overall, indent=4,
  ensure_ascii=False)` under `<output>/<agent>/<task>/`;
- AB src/typings/output.py: TaskClientOutput(error, info, output: TaskOutput(index, status,
  result, history)); AB src/typings/status.py: the SampleStatus values;
- AB src/client/task.py::calculate_overall: `total`, `validation` (status fractions, keyed by
  the enum, which json writes as its value; average/max/min history length), `custom`;
- VAB src/server/tasks/omnigibson/task.py and minecraft/task.py::calculate_overall;
- VAB src/server/tasks/omnigibson/container.py::execute: results, the rewrite of the answered
  user turn to `text + "Omitted.\\n"`; src/server/task.py::Session: roles user/agent;
- VAB src/analysis.py::analyze_output: walks the output folder, a folder holding overall.json is
  `<agent>/<task>` (the last two path parts), kept when the agent is in the config's
  definition.agent and in MODEL_MAP, the task in definition.task, and the file newer than
  `since`; the latest per (agent, task) wins; `validation` is mapped by VALIDATION_MAP_FUNC,
  which reads the SampleStatus *names* (x["COMPLETED"], ...).
"""

from __future__ import annotations

import datetime
import json
import os
import shutil
from collections import OrderedDict
from pathlib import Path

import pytest

from agent_runtime.cli import run_main
from agent_runtime.cli.report import main as report_main
from agent_runtime.formats.vab.layout_read import read_feedback, read_vab
from agent_runtime.formats.vab.prompting import system_prompt
from agent_runtime.layouts import detect_layout, export_run, load_runs
from agent_runtime.report import load_run, render_tables
from tests.conftest import read_jsonl

SAMPLE_STATUS_VALUES = {  # AB src/typings/status.py (name -> value), without the later QUIT
    "RUNNING": "running",
    "COMPLETED": "completed",
    "AGENT_CONTEXT_LIMIT": "agent context limit",
    "AGENT_VALIDATION_FAILED": "agent validation failed",
    "AGENT_INVALID_ACTION": "agent invalid action",
    "TASK_LIMIT_REACHED": "task limit reached",
    "UNKNOWN": "unknown",
    "TASK_ERROR": "task error",
}


def harness_calculate_overall(outputs: list[dict], task: str) -> dict:
    """AB src/client/task.py::calculate_overall plus the task's own, re-written from reading."""
    statistics = {v: 0 for v in SAMPLE_STATUS_VALUES.values()}
    for out in outputs:
        statistics[out["status"]] += 1
    for v in SAMPLE_STATUS_VALUES.values():
        statistics[v] /= len(outputs)
    lengths = [len(out["history"]) for out in outputs]
    statistics["average_history_length"] = sum(lengths) / len(outputs)
    statistics["max_history_length"] = max(lengths)
    statistics["min_history_length"] = min(lengths)
    average_reward = 0
    success_count = 0
    for out in outputs:
        result = out["result"]
        if isinstance(result, dict) and "success" in result:
            if result["success"]:
                success_count += 1
                average_reward += 1
            elif task == "omnigibson":
                r0, r1 = result["initial_reward"], result["final_reward"]
                average_reward += max(0, (r1 - r0) / (1.0 - r0))
            else:
                average_reward += max(0, result["final_reward"])
    custom = {
        "total_count": len(outputs),
        "success_count": success_count,
        "success_rate": success_count / len(outputs),
        "average_reward": average_reward / len(outputs),
    }
    return {"total": len(outputs), "validation": statistics, "custom": custom}


# VAB src/analysis.py::VALIDATION_MAP_FUNC: label -> how it reads `validation`.
VALIDATION_MAP = {
    "Completed": lambda x: x["COMPLETED"],
    "Context Limit Exceeded": lambda x: x["AGENT_CONTEXT_LIMIT"],
    "Invalid Format": lambda x: x["AGENT_VALIDATION_FAILED"],
    "Invalid Action": lambda x: x["AGENT_INVALID_ACTION"],
    "Task Limit Exceeded": lambda x: sum(
        x[t] for t in x if t in ["UNKNOWN", "TASK_ERROR", "TASK_LIMIT_REACHED"]
    ),
}
# Its MODEL_MAP opens with this entry (the agent VAB's configs name); the rest are AgentBench's.
HARNESS_MODEL_MAP = {"gpt-4o-2024-05-13": "gpt-4o-2024-05-13", "gpt-4": "gpt-4"}


def harness_analyze_output(config: dict, output: str, since: float, model_map: dict) -> dict:
    """VAB src/analysis.py::analyze_output's discovery and reading, re-written from reading."""
    agents = set(config["definition"]["agent"]).intersection(set(model_map))
    tasks = list(config["definition"]["task"])
    found: OrderedDict = OrderedDict()
    for root, _dirs, files in os.walk(output):
        if "overall.json" not in files:
            continue
        root = os.path.abspath(root)
        parts = root.split("/")
        if len(parts) < 2:
            continue
        agent, task = parts[-2], parts[-1]
        mtime = os.path.getmtime(os.path.join(root, "overall.json"))
        if agent not in agents or task not in tasks or mtime < since:
            continue
        agent = model_map[agent]
        if agent in found and task in found[agent] and mtime < found[agent][task]["time"]:
            continue
        found.setdefault(agent, OrderedDict())[task] = {
            "file": os.path.join(root, "overall.json"),
            "time": mtime,
        }
    for agent in found:
        for task in found[agent]:
            entry = found[agent][task]
            entry["time"] = datetime.datetime.fromtimestamp(entry["time"]).strftime(
                "%Y-%m-%d %H:%M:%S"
            )
            with open(entry["file"], encoding="utf-8") as f:
                entry["overall"] = json.load(f)
            if "validation" in entry["overall"]:
                entry["overall"]["validation"] = {
                    label: fn(entry["overall"]["validation"])
                    for label, fn in VALIDATION_MAP.items()
                }
    return found


def agent_run(*args: str) -> int:
    return run_main([*args, "--no-progress", "--no-report"])


@pytest.fixture(scope="module")
def og_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("og") / "run"
    assert (
        agent_run(
            "--env",
            "omnigibson",
            "--episodes",
            "8",
            "--inject-failures",
            "0.3",
            "--model",
            "Quirky-7B",
            "--out",
            str(out),
        )  # fmt: skip
        == 0
    )
    return out


@pytest.fixture(scope="module")
def mc_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("mc") / "run"
    assert (
        agent_run(
            "--env", "minecraft", "--episodes", "6", "--policy", "random", "--out", str(out)
        )  # fmt: skip
        == 0
    )
    return out


# -- export -------------------------------------------------------------------------------------
def test_export_writes_runs_jsonl_and_overall_as_the_assigner_does(og_run, tmp_path):
    out = export_run(og_run, "vab", into=tmp_path / "outputs")
    assert out == tmp_path / "outputs" / "Quirky-7B" / "omnigibson"
    assert sorted(p.name for p in out.iterdir()) == ["error.jsonl", "overall.json", "runs.jsonl"]
    lines = read_jsonl(out / "runs.jsonl")
    ours = {e.episode_id: e for e in load_run(og_run).episodes}
    assert len(lines) == len(ours)
    prompt = system_prompt("omnigibson")
    for line in lines:
        assert list(line) == ["index", "error", "info", "output", "time"]
        assert line["error"] is None and set(line["time"]) == {"timestamp", "str"}
        output = line["output"]
        assert list(output) == ["index", "status", "result", "history"]
        assert output["index"] == line["index"]
        assert output["status"] in SAMPLE_STATUS_VALUES.values()
        record = ours[f"test/{line['index']}"]
        assert output["status"] == record.sample_status
        assert output["result"] == {
            "success": record.success,
            "initial_reward": record.initial_reward,
            "final_reward": record.final_reward,
        }
        history = output["history"]
        assert history[0] == {"role": "system", "content": prompt}
        assert len(history) == 1 + 2 * record.num_steps
        assert [h["role"] for h in history[1:3]] == ["user", "agent"]
        first = history[1]["content"]
        assert first[0]["type"] == "text" and first[0]["text"].startswith("Your task goal is: ")
        assert first[0]["text"].endswith("Vision Input: Omitted.\n")
        assert "ACTION:" in history[2]["content"]
    overall = json.loads((out / "overall.json").read_text())
    assert overall == harness_calculate_overall([x["output"] for x in lines], "omnigibson")
    summary = json.loads((og_run / "summary.json").read_text())
    assert overall["custom"]["success_rate"] == pytest.approx(summary["success_rate"])
    assert overall["custom"]["average_reward"] == pytest.approx(summary["average_reward"])
    assert "COMPLETED" not in overall["validation"]  # calculate_overall writes values only


def test_vab_analysis_finds_and_reads_an_exported_overall(og_run, tmp_path):
    config = {"definition": {"agent": {"Quirky-7B": {}}, "task": {"omnigibson": {}}}}
    model_map = {**HARNESS_MODEL_MAP, "Quirky-7B": "Quirky-7B"}  # a VAB user adds the agent
    # As calculate_overall writes it, VALIDATION_MAP_FUNC's x["COMPLETED"] fails, exactly as on
    # a folder the harness wrote itself (see the hand-built one below).
    export_run(og_run, "vab", into=tmp_path / "plain")
    with pytest.raises(KeyError, match="COMPLETED"):
        harness_analyze_output(config, str(tmp_path / "plain"), 0.0, model_map)
    export_run(og_run, "vab", into=tmp_path / "outputs", vab_analysis_keys=True)
    found = harness_analyze_output(config, str(tmp_path / "outputs"), 0.0, model_map)
    entry = found["Quirky-7B"]["omnigibson"]
    assert entry["file"] == str(tmp_path / "outputs/Quirky-7B/omnigibson/overall.json")
    written = json.loads(Path(entry["file"]).read_text())
    assert entry["overall"]["custom"] == written["custom"]
    assert entry["overall"]["validation"]["Completed"] == written["validation"]["completed"]
    limit = sum(written["validation"][s] for s in ("unknown", "task error", "task limit reached"))
    assert entry["overall"]["validation"]["Task Limit Exceeded"] == pytest.approx(limit)
    # With MODEL_MAP as VAB ships it, only AgentBench's named models are reported.
    assert harness_analyze_output(config, str(tmp_path / "outputs"), 0.0, HARNESS_MODEL_MAP) == {}


def test_errors_go_to_error_jsonl(og_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(og_run, run)
    with open(run / "errors.jsonl", "a") as f:
        f.write(json.dumps({"episode_id": "test/150", "error": "BackendError: boom"}) + "\n")
    out = export_run(run, "vab", into=tmp_path / "o")
    (line,) = read_jsonl(out / "error.jsonl")
    assert line["index"] == 150 and line["error"] == "AGENT_FAILED"
    assert line["info"] == "BackendError: boom" and line["output"] is None
    (back,) = read_vab(tmp_path / "o")
    assert any("only in error.jsonl" in c for c in back.caveats)


# -- read back ----------------------------------------------------------------------------------
def _prefix_matches(ours: list[bool], back: list[bool], success: bool) -> bool:
    if success:
        return back == ours
    return back in (ours, ours[:-1])  # the unlogged last round of an unsuccessful sample


def test_an_exported_run_reads_back(og_run, mc_run, tmp_path):
    for run_dir, task in ((og_run, "omnigibson"), (mc_run, "minecraft")):
        root = tmp_path / task
        export_run(run_dir, "vab", into=root, model="m")
        assert detect_layout(root) == "vab"
        (back,) = load_runs(root)
        assert back.source == "visualagentbench" and back.label == f"m/{task}"
        ours = {e.episode_id: e for e in load_run(run_dir).episodes}
        assert {e.episode_id for e in back.episodes} == set(ours)
        for e in back.episodes:
            mine = ours[e.episode_id]
            assert (e.split, e.instruction, e.success) == (
                mine.split,
                mine.instruction,
                mine.success,
            )
            assert e.sample_status == mine.sample_status and e.num_steps == mine.num_steps
            assert e.vab_reward == pytest.approx(mine.vab_reward)
            assert _prefix_matches(mine.action_outcomes, e.action_outcomes, mine.success)
        mine_steps = {(s["episode_id"], s["env_step"]): s for s in load_run(run_dir).steps}
        for s in back.steps:
            if s["success"] is not None and s["feedback"] is not None:
                theirs = mine_steps[(s["episode_id"], s["env_step"])]
                assert (s["action_name"], s["feedback"], s["success"]) == (
                    theirs["action_name"],
                    theirs["feedback"],
                    theirs["success"],
                )


def _og_turn(feedback: str, held: str, room: str, first: str = "") -> dict:
    text = (
        f"{first}Action Feedback: {feedback}\nAt Hand Object: {held}\n"
        f"Current Room: {room}.\nVision Input: Omitted.\n"
    )
    return {"role": "user", "content": [{"type": "text", "text": text}]}


def write_vab_folder(root: Path) -> Path:
    """`outputs/omnigibson/gpt-4o-2024-05-13/omnigibson/` as the assigner writes it: one sample
    that succeeds in two rounds, one that hits the task limit after a failed grasp."""
    out = root / "gpt-4o-2024-05-13" / "omnigibson"
    out.mkdir(parents=True)
    first = (
        "Your task goal is: There are 4 beer bottles on a countertop in the kitchen. Please put "
        "all of them into the fridge.\nThe reachable rooms during the task are: kitchen_0.\n"
    )
    fb = 'The last action is `{}`, the feedback is "{}".'
    reply = "OBSERVATION: x\nTHOUGHT: y\nACTION: {}"
    ok_history = [
        {"role": "system", "content": system_prompt("omnigibson")},
        _og_turn("None actions before.", "None.", "kitchen_0", first),
        {"role": "agent", "content": reply.format("move(1.bottle)")},
        _og_turn(fb.format("move(1.bottle)", "Moved successfully!"), "None.", "kitchen_0"),
        {"role": "agent", "content": reply.format("grasp(1.bottle)")},
    ]
    bad_history = ok_history[:2] + [
        {"role": "agent", "content": reply.format("grasp(1.bottle)")},
        _og_turn(
            fb.format(
                "grasp(1.bottle)", "Cannot grasp! The object is not within reach of the robot!"
            ),
            "None.",
            "kitchen_0",
        ),
        {"role": "agent", "content": reply.format("turn_left()")},
    ]
    samples = [
        (3, "completed", {"success": True, "initial_reward": 0.0, "final_reward": 1.0}, ok_history),
        (
            4,
            "task limit reached",
            {"success": False, "initial_reward": 0.0, "final_reward": 0.25},
            bad_history,
        ),
    ]
    outputs = []
    with open(out / "runs.jsonl", "a+", encoding="utf-8") as f:
        for index, status, result, history in samples:
            output = {"index": index, "status": status, "result": result, "history": history}
            outputs.append(output)
            line = {"index": index, "error": None, "info": None, "output": output}
            f.write(json.dumps({**line, "time": {"timestamp": 1, "str": "x"}}) + "\n")
    overall = harness_calculate_overall(outputs, "omnigibson")
    (out / "overall.json").write_text(json.dumps(overall, indent=4, ensure_ascii=False))
    return root


def test_a_harness_folder_is_read(tmp_path):
    root = write_vab_folder(tmp_path / "outputs" / "omnigibson")
    config = {"definition": {"agent": {"gpt-4o-2024-05-13": {}}, "task": {"omnigibson": {}}}}
    with pytest.raises(KeyError, match="COMPLETED"):  # VAB's analysis.py on VAB's own output
        harness_analyze_output(config, str(tmp_path / "outputs"), 0.0, HARNESS_MODEL_MAP)
    (run,) = read_vab(root)
    assert run.label == "gpt-4o-2024-05-13/omnigibson" and run.config["env"] == "VAB-OmniGibson-v0"
    ok, bad = sorted(run.episodes, key=lambda e: e.episode_id)
    assert ok.success and ok.action_outcomes == [True, True] and ok.num_steps == 2
    assert ok.instruction.startswith("There are 4 beer bottles")
    assert ok.split not in ("", "test")  # the activity of tasks.txt index 3
    assert not bad.success and bad.action_outcomes == [False]  # last round: not logged
    assert bad.stop_reason == "task_limit_reached" and bad.vab_reward == pytest.approx(0.25)
    failed = next(s for s in run.steps if s["success"] is False)
    assert (
        failed["feedback"].startswith("Cannot grasp!")
        and failed["action_name"] == "grasp(1.bottle)"
    )
    text = render_tables([run])
    assert "1 unsuccessful samples end with a round whose outcome VAB never logs" in text


def test_feedback_lines_of_both_envs():
    mc = (
        'Feedback on the Action: Your last action "craft("stick", 4)" can not be executed. '
        "Not enough materials for 4 stick.\nYour Inventory: Now your inventory has nothing.\n"
    )
    assert read_feedback(mc, "minecraft") == (
        'craft("stick", 4)',
        "Not enough materials for 4 stick.",
        False,
    )
    assert read_feedback(mc.replace("can not be", "has been"), "minecraft")[2] is True
    og = 'Action Feedback: The last action is `turn_left()`, the feedback is "Turned left successfully!".\nAt Hand Object: None.\n'
    assert read_feedback(og, "omnigibson") == ("turn_left()", "Turned left successfully!", True)
    assert (
        read_feedback("Action Feedback: None actions before.\nAt Hand Object: x", "omnigibson")
        is None
    )


def test_agent_report_prints_a_vab_folder_beside_our_run(og_run, tmp_path, capsys):
    root = write_vab_folder(tmp_path / "outputs")
    (root / "gpt-4o-2024-05-13" / "css").mkdir()  # another VAB task: not read, not an error
    (root / "gpt-4o-2024-05-13" / "css" / "runs.jsonl").write_text("")
    html = tmp_path / "cmp.html"
    assert report_main([str(og_run), str(root), "--out", str(html)]) == 0
    printed = capsys.readouterr().out
    assert "visualagentbench" in html.read_text()
    header = next(line for line in printed.splitlines() if line.startswith("split"))
    assert "run" in header and "vab:gpt-4o-2024-05-13/omnigibson" in header
    assert "Failure modes (INFUSER Table 8)" in printed and "Notes" in printed


def test_agent_report_export_vab(og_run, tmp_path, capsys):
    into = tmp_path / "outputs"
    argv = [str(og_run), "--export", "vab", "--into", str(into), "--vab-analysis-keys"]
    assert report_main(argv) == 0
    captured = capsys.readouterr()
    assert "exported (vab)" in captured.out and "181" in captured.err
    overall = json.loads((into / "Quirky-7B/omnigibson/overall.json").read_text())
    assert overall["validation"]["COMPLETED"] == overall["validation"]["completed"]
    assert report_main([str(og_run), "--export", "eb"]) == 2
