"""The real-harness client against a fake container that runs a symbolic simulator behind the
VAB socket protocol: the same calls give the same feedback and outcome as in-process."""

from __future__ import annotations

import asyncio
import json

import pytest

from agent_runtime.adapters.vab_real import RealMinecraftEnv, RealOmniGibsonEnv
from agent_runtime.formats.vab.episode import VABConfig, run_vab_episode
from agent_runtime.policies import make_policy
from tests.fakes.vab_container import FakeVABContainer, free_port


def _symbolic(kind: str):
    if kind == "omnigibson":
        from agent_runtime.adapters.vab_omnigibson.env import OmniGibsonEnv

        return OmniGibsonEnv()
    from agent_runtime.adapters.vab_minecraft.env import MinecraftEnv

    return MinecraftEnv()


@pytest.mark.parametrize(("kind", "episode"), [("omnigibson", "test/7"), ("minecraft", "test/3")])
def test_real_client_reproduces_the_symbolic_episode(kind: str, episode: str, tmp_path) -> None:
    local = asyncio.run(
        run_vab_episode(_symbolic(kind), make_policy("expert"), episode, VABConfig())
    )
    assert local.record.success
    calls = [s.action_name for s in local.steps]
    replay = tmp_path / "calls.json"
    replay.write_text(json.dumps({episode: calls}))

    port = free_port()
    container = FakeVABContainer(_symbolic(kind), episode, port)
    container.start()
    real_cls = RealOmniGibsonEnv if kind == "omnigibson" else RealMinecraftEnv
    index = int(episode.split("/")[1])
    tasks = [{"task": "t"}] * (index + 1)
    env = real_cls(port=port, timeout=20, tasks=tasks)
    try:
        remote = asyncio.run(
            run_vab_episode(env, make_policy(f"replay:{replay}"), episode, VABConfig())
        )
    finally:
        env.close()
    container.join(timeout=20)
    assert container.error is None and container.acknowledged == "okay"
    assert remote.record.success and remote.record.num_steps == local.record.num_steps
    assert [s.feedback for s in remote.steps[:-1]] == [s.feedback for s in local.steps[:-1]]
    assert [s.success for s in remote.steps[:-1]] == [s.success for s in local.steps[:-1]]
    assert remote.record.instruction.strip() and remote.record.final_reward == pytest.approx(
        local.record.final_reward
    )


def test_real_envs_know_the_task_tables_and_launch_containers(tmp_path) -> None:
    og, mc = RealOmniGibsonEnv(), RealMinecraftEnv()
    assert og.task_fields(0) == {"task": "assembling_gift_baskets", "scene": "Beechwood_0_int"}
    assert len(og._default_tasks()) == 181 and len(mc._default_tasks()) == 116
    assert mc.task_fields(1)["task"]
    with pytest.raises(ValueError, match="out of range"):
        og.task_fields(181)
    # `launch` starts the container command with the task fields; here a stand-in process that
    # records its arguments, then a fake container answers on the port.
    port = free_port()
    marker = tmp_path / "launched.txt"
    launch = f"sh -c 'echo {{task}} {{scene}} {{port}} > {marker}'"
    container = FakeVABContainer(_symbolic("omnigibson"), "test/0", port)
    container.start()
    env = RealOmniGibsonEnv(port=port, timeout=20, launch=launch)
    try:
        obs, info = env.reset(options={"episode_id": "test/0"})
        assert info["task"] == "assembling_gift_baskets" and info["rooms"]
        assert obs["text"].startswith("Your task goal is: ")
        env.step("OBSERVATION: x\nTHOUGHT: y\nACTION: done()")
        assert env._proc is not None
        env._proc.wait(timeout=20)  # the stand-in command exits by itself
    finally:
        env.close()
    container.join(timeout=20)
    assert marker.read_text().split() == ["assembling_gift_baskets", "Beechwood_0_int", str(port)]
