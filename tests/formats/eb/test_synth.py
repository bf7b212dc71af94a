from __future__ import annotations

import json
import re

import pytest

from agent_runtime.actions import ActionSpace
from agent_runtime.cli.synth import main as synth_main
from agent_runtime.envs import make_env
from agent_runtime.formats.eb.prompting import EBPromptBuilder, HistoryEntry, PromptOptions
from agent_runtime.formats.eb.synth import prompts
from agent_runtime.formats.eb.synth.trajectory import collect
from agent_runtime.synth.examples import read_examples
from tests.conftest import read_jsonl
from tests.fakes.openai_server import FakeOpenAIServer


def run(*args: str) -> int:
    return synth_main(list(args))


@pytest.fixture(scope="module")
def template_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "run"
    assert (
        run(
            "--env",
            "habitat",
            "--episodes",
            "24",
            "--rho",
            "1.0",
            "--annotator",
            "template",
            "--injector",
            "taxonomy",
            "--out",
            str(out),
        )
        == 0
    )
    return out


def _replayed_feedback(env_name, episode_id, prefix, action_id):
    env = make_env(env_name)
    env.reset(seed=0, options={"episode_id": episode_id})
    for a in prefix:
        env.step(a)
    _, _, _, _, info = env.step(action_id)
    return info["feedback"]


def test_template_pipeline_writes_exports_and_stats(template_run):
    stats = json.loads((template_run / "stats.json").read_text())
    assert stats["trajectories"] == 24 and stats["failure_examples"] > 0
    assert stats["success_examples"] == stats["steps"]
    rows = json.loads((template_run / "llamafactory" / "infuser_eb_habitat.json").read_text())
    info = json.loads((template_run / "llamafactory" / "dataset_info.json").read_text())
    entry = info["infuser_eb_habitat"]
    assert entry["formatting"] == "sharegpt" and entry["file_name"] == "infuser_eb_habitat.json"
    assert entry["columns"] == {"messages": "messages", "images": "images"}
    for row in rows:
        assert [m["role"] for m in row["messages"]] == ["user", "assistant"] and row["images"] == []
        json.loads(row["messages"][1]["content"])
    lines = [
        json.loads(line)
        for line in (template_run / "openai_finetune.jsonl").read_text().splitlines()
    ]
    assert len(lines) == len(rows)
    assert all([m["role"] for m in line["messages"]] == ["user", "assistant"] for line in lines)


def test_examples_follow_eqs_5_to_9_and_feedback_is_the_simulators(template_run):
    examples = read_examples(template_run / "examples.jsonl")
    by_episode: dict[str, list] = {}
    for e in examples:
        by_episode.setdefault(e.episode_id, []).append(e)
    checked = 0
    for episode_id, items in list(by_episode.items())[:8]:
        traj = collect("EB-Habitat-v0", episode_id)
        builder = EBPromptBuilder(
            "eb_habitat", PromptOptions(variant="infuser", language_only=True), traj.split
        )
        for e in items:
            out = json.loads(e.output)
            ids = [p["action_id"] for p in out["executable_plan"]]
            history = [HistoryEntry(s.action_id, s.feedback) for s in traj.steps[: e.step]]
            if e.kind == "success":
                assert e.input == builder.render_text(traj.instruction, traj.actions, history)
                assert ids == traj.plan[e.step :]
                continue
            failed = e.meta["failed_action_id"]
            assert failed != traj.plan[e.step]
            feedback = _replayed_feedback("EB-Habitat-v0", episode_id, traj.plan[: e.step], failed)
            assert e.meta["feedback"] == feedback
            expected = builder.render_text(
                traj.instruction, traj.actions, [*history, HistoryEntry(failed, feedback)]
            )
            assert e.input.startswith(expected)
            assert (
                "The expert demonstration shows these actions would complete the task from this point:"
                in e.input
            )
            assert all(f'"action_id": {i}' in e.input for i in ids)
            # the recovery plan really completes the task from the post-failure state
            env = make_env("EB-Habitat-v0")
            env.reset(seed=0, options={"episode_id": episode_id})
            for a in [*traj.plan[: e.step], failed, *ids]:
                _, _, _, _, info = env.step(a)
            assert info["task_success"]
            checked += 1
    assert checked > 0
    assert all(
        1 <= e.step <= len(collect("EB-Habitat-v0", e.episode_id).steps) - 2
        for e in examples
        if e.kind == "failure"
    )


def test_guidance_none_and_paper_layout(tmp_path):
    out = tmp_path / "ablation"
    assert run("--episodes", "4", "--rho", "1.0", "--guidance", "none", "--out", str(out)) == 0
    failures = [e for e in read_examples(out / "examples.jsonl") if e.kind == "failure"]
    assert failures and not any("expert demonstration shows" in e.input for e in failures)
    paper = tmp_path / "paper"
    assert run("--episodes", "4", "--rho", "1.0", "--layout", "paper", "--out", str(paper)) == 0
    failures = [e for e in read_examples(paper / "examples.jsonl") if e.kind == "failure"]
    assert failures[0].input.startswith(
        "You are an expert at analyzing visual scenes and generating recovery strategies"
    )
    assert "- Action attempted: " in failures[0].input and failures[0].input.rstrip().endswith(
        failures[0].input.split("Available Actions (0-69):\n")[1].rstrip()
    )


def test_prompts_are_the_appendix_prompts_with_fields_filled():
    traj = collect("EB-Habitat-v0", "base/1")
    system, user = prompts.failure_candidate(traj, 1)
    assert system.startswith(
        "You are an expert at analyzing robot task execution trajectories and identifying plausible alternative actions"
    )
    assert (
        "IMPORTANT: The alternative action MUST be from the provided action space list." in system
    )
    assert (
        f"Task: {traj.instruction}" in user
        and f"Current expert action (step 2/{len(traj.steps)}): {traj.steps[1].action_name}" in user
    )
    assert (
        f'suggest ONE plausible alternative action that could be taken instead of "{traj.steps[1].action_name}".'
        in user
    )
    system, user = prompts.expert_reasoning(traj, 0)
    assert "The executable_plan has been mapped to the following action IDs: [" in user
    assert user.endswith("Please incorporate this exact executable_plan in your response.")
    recovery = prompts.failure_recovery(
        traj, 1, 33, "Last action is invalid. x", traj.plan[1:], guidance=True
    )
    assert (
        "- Action attempted: pick up the apple (id: 33)\n- Failure reason: Last action is invalid. x"
        in recovery
    )
    assert "Available Actions (0-69):\naction id 0: navigate to the cabinet 7" in recovery
    for text in (system, user, recovery):
        assert not re.search(r"\{[a-z_]+\}", text)


def _fake_llm(calls: list[str]):
    bad_candidates = iter(["not an action", "__expert__"])

    def reply(body):
        system = (
            body["messages"][0]["content"]
            if isinstance(body["messages"][0]["content"], str)
            else ""
        )
        user = body["messages"][-1]["content"]
        text = user if isinstance(user, str) else "\n".join(p.get("text", "") for p in user)
        if system.startswith("You are an expert at analyzing robot task execution"):
            calls.append("candidate")
            current = re.search(r'instead of "([^"]+)"', text).group(1)
            choice = next(bad_candidates, None)
            if choice == "__expert__":
                choice = current
            if choice is None:
                names = re.findall(r"action id \d+: (.+)", text)
                choice = next(n for n in names if n.startswith("pick up the") and n != current)
            return json.dumps({"alternative_action": choice, "reasoning": "plausible"})
        if "mapped to the following action IDs: " in text:
            calls.append("expert")
            plan = json.loads(text.split("mapped to the following action IDs: ")[1].split("\n")[0])
        else:
            calls.append("recovery")
            block = text.split("would complete the task from this point:\n\n```\n")[1].split("```")[
                0
            ]
            plan = json.loads(block)
        return json.dumps(
            {
                "visual_state_description": "v",
                "reasoning_and_reflection": "because",
                "language_plan": "steps",
                "executable_plan": plan,
            }
        )

    return reply


def test_llm_annotator_and_injector_through_a_fake_server_with_cache(tmp_path):
    calls: list[str] = []
    cache = tmp_path / "cache"
    with FakeOpenAIServer(reply=_fake_llm(calls)) as srv:
        args = [
            "--episodes",
            "3",
            "--split",
            "base",
            "--rho",
            "1.0",
            "--annotator",
            "llm",
            "--injector",
            "llm",
            "--model",
            "annotator",
            "--base-url",
            srv.base_url,
            "--cache",
            str(cache),
        ]
        assert run(*args, "--out", str(tmp_path / "a"), "--concurrency", "1") == 0
        first = len(srv.requests)
        assert first > 0 and "candidate" in calls and "recovery" in calls
        rejections = read_jsonl(tmp_path / "a" / "rejections.jsonl")
        reasons = {r["reason"] for r in rejections}
        assert any(r.startswith("not in the action space") for r in reasons)
        assert "same as the expert action" in reasons
        examples = read_examples(tmp_path / "a" / "examples.jsonl")
        assert {e.meta["annotation"] for e in examples} == {"llm"}
        assert any(e.meta.get("injector") == "llm" for e in examples if e.kind == "failure")
        assert run(*args, "--out", str(tmp_path / "b"), "--concurrency", "1") == 0
        assert len(srv.requests) == first  # everything came from the cache
    assert (
        read_jsonl(tmp_path / "a" / "episodes.jsonl")
        and json.loads((tmp_path / "b" / "stats.json").read_text())["failure_examples"] > 0
    )


def test_resume_adds_only_missing_episodes(tmp_path):
    out = tmp_path / "run"
    assert run("--episodes", "3", "--rho", "0.5", "--out", str(out)) == 0
    assert run("--episodes", "3", "--out", str(out)) == 2  # refuses to overwrite
    assert run("--episodes", "6", "--rho", "0.5", "--out", str(out), "--resume") == 0
    ids = [r["episode_id"] for r in read_jsonl(out / "episodes.jsonl")]
    assert len(ids) == 6 and len(set(ids)) == 6


def test_alfred_record_plans_as_the_source(tmp_path):
    out = tmp_path / "alfred"
    assert (
        run(
            "--env",
            "alfred",
            "--episodes",
            "6",
            "--rho",
            "1.0",
            "--source",
            "record",
            "--out",
            str(out),
        )
        == 0
    )
    stats = json.loads((out / "stats.json").read_text())
    assert stats["trajectories"] == 6 and stats["failure_examples"] > 0


def test_action_list_helper():
    assert prompts.action_list(ActionSpace.of(["a", "b"])) == "action id 0: a\naction id 1: b"


def test_synth_options_come_from_the_options_model(tmp_path, capsys):
    import json as _json

    cfg = tmp_path / "synth.yaml"
    cfg.write_text("env: habitat\nepisodes: 3\nrho: 1.0\n")
    out = tmp_path / "s"
    assert synth_main(["--config", str(cfg), "--out", str(out)]) == 0
    recorded = _json.loads((out / "config.json").read_text())
    assert recorded["episodes"] == 3 and recorded["rho"] == 1.0 and "api_key" not in recorded
    capsys.readouterr()
    for bad, says in (
        (["--rho", "2"], "--rho"),
        (["--episodes", "301", "--env", "alfred"], "has 300 episodes"),
        (["--annotator", "llm"], "need --model NAME and --base-url URL"),
        (["--env", "minecraft", "--layout", "paper"], "apply to EmbodiedBench envs"),
    ):
        assert synth_main([*bad, "--out", str(tmp_path / "x")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and says in err[0], err
