"""INFUSER synthesis on the VAB simulators: conversations, executed failures, LLM paths."""

from __future__ import annotations

import asyncio
import json
import random

import pytest

from agent_runtime.cli.synth import main as synth_main
from agent_runtime.formats.vab import synth as vs
from agent_runtime.formats.vab.calls import parse_action
from agent_runtime.formats.vab.prompting import system_prompt
from agent_runtime.policies.base import Generation, GenerationRequest
from agent_runtime.synth.records import Rejections


@pytest.mark.parametrize(("env", "vab"), [("minecraft", "minecraft"), ("omnigibson", "omnigibson")])
def test_agent_synth_writes_conversations_with_executed_failures(tmp_path, env, vab) -> None:
    out = tmp_path / env
    assert synth_main(["--env", env, "--episodes", "4", "--rho", "1.0", "--out", str(out)]) == 0
    rows = [json.loads(line) for line in (out / "examples.jsonl").read_text().splitlines()]
    failures = [r for r in rows if r["kind"] == "failure"]
    assert failures and any(r["kind"] == "success" for r in rows)
    env_id = "VAB-Minecraft-v0" if env == "minecraft" else "VAB-OmniGibson-v0"
    for r in rows:
        msgs = r["messages"]
        assert msgs[0] == {"role": "system", "content": system_prompt(vab)}
        assert all(
            m["content"][0]["text"].endswith("Vision Input: Omitted.\n") for m in msgs[1:-1:2]
        )
        pa = parse_action(r["output"], vab)
        assert pa.ok and not pa.terminate
    for r in failures:
        meta = r["meta"]
        assert parse_action(r["output"], vab).action == meta["recovery_action"]
        assert (
            meta["feedback"] in msgs_text(r["messages"][-1]) and not meta["failed_action_succeeded"]
        )
        # Re-executing the failure from a fresh replay gives the same feedback (no hard-coding).
        traj = vs.collect(env_id, r["episode_id"])
        again = vs.execute_failure(traj, r["step"], meta["failed_action"])
        assert again.feedback == meta["feedback"] and not again.success and again.recovered
    lf = json.loads((out / "llamafactory" / f"infuser_vab_{env}.json").read_text())
    assert lf[0]["messages"][0]["role"] == "system" and lf[0]["messages"][-1]["role"] == "assistant"
    openai_rows = (out / "openai_finetune.jsonl").read_text().splitlines()
    assert (
        len(openai_rows) == len(rows)
        and json.loads(openai_rows[0])["messages"][0]["role"] == "system"
    )
    stats = json.loads((out / "stats.json").read_text())
    assert stats["failure_examples"] == len(failures) and stats["env"] == env_id


def msgs_text(message) -> str:
    return "".join(p["text"] for p in message["content"])


class FakeLLM:
    name = "fake-llm"

    def __init__(self, answers: list[str]) -> None:
        self.answers = answers
        self.requests: list[GenerationRequest] = []

    async def generate(self, request: GenerationRequest) -> Generation:
        self.requests.append(request)
        return Generation(text=self.answers.pop(0) if self.answers else "")

    async def aclose(self) -> None:
        return None


def test_llm_injector_validates_candidates_and_falls_back() -> None:
    traj = vs.collect("VAB-Minecraft-v0", "test/3")
    t = 2
    rej = Rejections()
    llm = FakeLLM(
        [
            "no json here",
            json.dumps({"alternative_action": traj.steps[t].call, "reasoning": "same"}),
            json.dumps({"alternative_action": 'smelt("stick", 2)', "reasoning": "wrong tool"}),
        ]
    )
    inj = vs.LLMVABInjector(llm)
    rng = random.Random(0)
    first = asyncio.run(inj.candidate(traj, t, rng, rej))
    second = asyncio.run(inj.candidate(traj, t, rng, rej))
    third = asyncio.run(inj.candidate(traj, t, rng, rej))
    assert first is not None and first.source == "taxonomy"
    assert second is not None and second.source == "taxonomy"
    assert third is not None and (third.call, third.source) == ('smelt("stick", 2)', "llm")
    assert [r.reason for r in rej.items] == ["not the JSON asked for", "same as the expert call"]
    user = llm.requests[0].messages[1]["content"]
    assert f"Correct action that should be taken: {traj.steps[t].call}" in user


def test_llm_annotator_uses_the_recovery_prompts() -> None:
    traj = vs.collect("VAB-OmniGibson-v0", "test/7")
    t = 1
    failure = vs.execute_failure(traj, t, "grasp(999.nothing)")
    assert not failure.success and failure.feedback.startswith("Invalid object id 999")
    llm = FakeLLM(
        ["OBSERVATION: x\nTHOUGHT: The id does not exist; use a visible one.\nACTION: y", ""]
    )
    ann = vs.LLMVABAnnotator(llm)
    rej = Rejections()
    text, source = asyncio.run(ann.recovery(traj, t, failure, rej))
    assert source == "llm" and text.startswith("The id does not exist; use a visible one.")
    assert llm.requests[0].messages[0]["content"] == system_prompt("omnigibson")
    assert "grasp(999.nothing)" in llm.requests[0].messages[1]["content"]
    _, source = asyncio.run(ann.recovery(traj, t, failure, rej))
    assert source == "template-fallback" and rej.items[0].stage == "recovery_reasoning"
