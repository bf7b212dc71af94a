"""The VAB episode loop, the scripted policies in VAB format, and the real-harness socket client,
through a toy env and a fake container that speaks the harness protocol."""

from __future__ import annotations

import asyncio
import json

import pytest

from agent_runtime.adapters.vab_real import ProtocolError, RealOmniGibsonEnv, parse_message
from agent_runtime.formats.vab.episode import VABConfig, run_vab_episode, vab_reward
from agent_runtime.policies import make_policy
from agent_runtime.policies.base import Generation, GenerationRequest
from tests.fakes.toy_vab import ToyVABEnv
from tests.fakes.vab_container import FakeVABContainer, free_port


class Scripted:
    """Answers with fixed replies in order and keeps every request."""

    name = "scripted"

    def __init__(self, replies: list[str]) -> None:
        self.replies = list(replies)
        self.requests: list[GenerationRequest] = []

    async def generate(self, request: GenerationRequest) -> Generation:
        self.requests.append(request)
        return Generation(text=self.replies.pop(0) if self.replies else "ACTION: done()")

    async def aclose(self) -> None:
        return None


def run(env, policy, config: VABConfig | None = None):
    return asyncio.run(run_vab_episode(env, policy, "test/0", config or VABConfig()))


def test_invalid_outputs_are_counted_and_the_next_turn_shows_the_feedback() -> None:
    policy = Scripted(
        [
            "I think I should press the button.",  # no ACTION
            "OBSERVATION: a\nTHOUGHT: b\nACTION: press(1.button)",
            "OBSERVATION: a\nTHOUGHT: b\nACTION: toggle_on(1.button)",
        ]
    )
    result = run(ToyVABEnv(), policy)
    rec, steps = result.record, result.steps
    assert rec.success and rec.stop_reason == "success" and rec.sample_status == "completed"
    assert [s.status for s in steps] == ["invalid_output", "invalid_output", "ok"]
    assert [s.parse_error_kind for s in steps[:2]] == ["missing_action", "unknown_function"]
    assert rec.planner_output_error == 1 and rec.action_outcomes == [False, False, True]
    # EmbodiedBench's accounting: invalid = failed calls + rejected replies.
    assert (rec.num_invalid_actions, rec.failed_actions) == (2, 0)
    # The second request shows the first turn text-only with "Omitted." and the harness's feedback.
    second = policy.requests[1].messages
    assert second[1]["content"][0]["text"].endswith("Vision Input: Omitted.\n")
    assert "You should include 'ACTION: <the action code>' in your response!" in json.dumps(
        second[-1]
    )
    assert second[2] == {"role": "assistant", "content": "I think I should press the button."}


def test_done_fails_the_episode_and_limits_end_it() -> None:
    rec = run(ToyVABEnv(), Scripted(["ACTION: done()"])).record
    assert not rec.success and rec.stop_reason == "task_failed" and rec.vab_reward == 0.0
    rec = run(ToyVABEnv(max_rounds=3), Scripted(["ACTION: move(2.lamp)"] * 5)).record
    assert rec.stop_reason == "task_limit_reached" and rec.num_steps == 3


def test_vab_reward_formulas() -> None:
    assert vab_reward("omnigibson", False, 0.5, 0.75) == 0.5
    assert vab_reward("omnigibson", True, 0.5, 0.5) == 1.0
    assert vab_reward("minecraft", False, 0.0, 0.3) == 0.3


def test_constrained_mode_sends_a_regex() -> None:
    policy = Scripted(["ACTION: toggle_on(1.button)"])
    run(ToyVABEnv(), policy, VABConfig(constrained=True))
    regex = policy.requests[0].response_regex
    assert (
        regex is not None and "1\\.button" in regex and policy.requests[0].response_schema is None
    )


@pytest.mark.parametrize("spec", ["expert", "random"])
def test_scripted_policies_speak_vab(spec: str) -> None:
    rec = run(ToyVABEnv(max_rounds=30), make_policy(spec)).record
    if spec == "expert":
        assert rec.success and rec.num_steps == 1


def test_inject_replaces_the_call_and_the_expert_recovers() -> None:
    rec = run(ToyVABEnv(), make_policy("expert", inject_failures=1.0)).record
    assert rec.injected_failures >= 1


def test_replay_emits_one_call_per_turn(tmp_path) -> None:
    path = tmp_path / "r.json"
    path.write_text(json.dumps({"test/0": ["move(2.lamp)", "toggle_on(1.button)"]}))
    result = run(ToyVABEnv(), make_policy(f"replay:{path}"))
    assert [s.action_name for s in result.steps] == ["move(2.lamp)", "toggle_on(1.button)"]
    assert result.record.success


# -- real harness client ------------------------------------------------------------------------
def test_parse_message() -> None:
    turn = parse_message(
        "Action Feedback: x\nVision Input: <IIMAGE>/og_logs/001.png</IIMAGE><RREWARD>0.25</RREWARD>"
    )
    assert turn == {
        "done": None,
        "reward": 0.25,
        "text": "Action Feedback: x\nVision Input: ",
        "image": "/og_logs/001.png",
    }
    assert parse_message("<RREWARD>1.0</RREWARD><DDONE>task completed successfully</DDONE>")[
        "done"
    ] == ("task completed successfully")
    with pytest.raises(ProtocolError):
        parse_message("hello")


def test_real_client_drives_a_container_over_the_socket_protocol(tmp_path) -> None:
    port = free_port()
    container = FakeVABContainer(ToyVABEnv(), "test/0", port)
    container.start()
    env = RealOmniGibsonEnv(
        port=port, timeout=10, image_root=str(tmp_path), tasks=[{"task": "toy", "scene": "Rs_int"}]
    )
    policy = Scripted(
        [
            "OBSERVATION: a\nTHOUGHT: b\nACTION: move(2.lamp)\nAction Feedback: echo",
            "OBSERVATION: a\nTHOUGHT: b\nACTION: toggle_on(1.button)",
        ]
    )
    try:
        result = run(env, policy)
    finally:
        env.close()
    container.join(timeout=10)
    assert container.error is None
    rec = result.record
    assert rec.success and rec.stop_reason == "success" and rec.num_steps == 2
    # The container received the post-processed replies and the end was acknowledged.
    assert container.replies[0] == "OBSERVATION: a\nTHOUGHT: b\nACTION: move(2.lamp)\n"
    assert container.acknowledged == "okay" and container.done == "task completed successfully"
    first = policy.requests[0].messages[-1]["content"]
    assert first[1]["image_url"]["url"] == f"data:image/png;base64,{tmp_path}/000.png"
    assert result.steps[0].feedback == "Moved successfully!" and result.steps[0].success
    assert result.record.instruction == "Please toggle on 1.button."


def test_agent_run_on_a_vab_env_writes_results_report_and_vab_metrics(tmp_path, monkeypatch):
    from agent_runtime import envs
    from agent_runtime.cli import run_main

    monkeypatch.setitem(
        envs.ENVS,
        "Toy-VAB-v0",
        envs.EnvInfo(
            "Toy-VAB-v0", "tests.fakes.toy_vab", "vab_omnigibson", ("test",), 5, "vab-call"
        ),
    )
    out = tmp_path / "run"
    code = run_main(
        [
            "--env",
            "Toy-VAB-v0",
            "--episodes",
            "5",
            "--policy",
            "expert",
            "--inject-failures",
            "0.5",
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"] == 5 and summary["success_rate"] == 1.0
    assert summary["average_reward"] == 1.0 and summary["sample_status"] == {"completed": 5}
    assert summary["injected_failures"] >= 1
    # Injected wrong objects fail with "not toggleable" and are classified by the VAB rules.
    assert summary["failure_taxonomy"]["rules"].get("unsupported-state-change", 0) >= 1
    assert (out / "report.html").exists()
    too_many = ["--env", "Toy-VAB-v0", "--episodes", "6", "--out", str(tmp_path / "x")]
    assert run_main([*too_many, "--no-progress"]) == 2


def test_a_context_limit_ends_the_sample_like_vab() -> None:
    from agent_runtime.errors import BackendError

    class Overflow(Scripted):
        async def generate(self, request):
            if len(self.requests) >= 2:
                raise BackendError(
                    "HTTP 400: This model's maximum context length is 8192 tokens; "
                    "your prompt has 9001 tokens"
                )
            return await super().generate(request)

    result = run(ToyVABEnv(), Overflow(["ACTION: move(2.lamp)"] * 3))
    assert result.error is None  # a result, not a crash: not retried on --resume
    rec = result.record
    assert rec.stop_reason == "agent_context_limit" and rec.sample_status == "agent context limit"
    assert rec.num_steps == 2 and not rec.success
