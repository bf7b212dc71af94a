"""`VAB-OmniGibson-v0`: per-turn text (OGS/agent.py), episode control (OGS/main.py,
OGS/agent.py), the expert over all 181 tasks and a random-call baseline."""

from __future__ import annotations

import random
import time

import gymnasium
import pytest

import agent_runtime.adapters  # noqa: F401  (registers the ids)
from agent_runtime.adapters.vab_omnigibson.env import OmniGibsonEnv
from agent_runtime.formats.vab.scripted import random_call, reply_text


def reply(action: str) -> str:
    return reply_text(action, "I see the scene.", "Next step.")


def start(index: int, seed: int = 0, **kwargs) -> tuple[OmniGibsonEnv, dict, dict]:
    env = OmniGibsonEnv(**kwargs)
    obs, info = env.reset(seed=seed, options={"episode_id": f"test/{index}"})
    return env, obs, info


def test_registered_and_made_by_id():
    env = gymnasium.make("VAB-OmniGibson-v0")
    obs, info = env.reset(seed=0, options={"episode_id": "test/172"})
    assert info["activity"] == "store_beer" and info["scene_name"] == "Beechwood_0_int"
    assert info["functions"] == "omnigibson" and info["split"] == "test"


def test_first_turn_text_is_the_harness_prompt():
    env, obs, info = start(172)  # store_beer in Beechwood_0_int
    goal = "There are 4 beer bottles on a countertop in the kitchen. Please put all of them into the fridge."
    rooms = (
        "private_office_0, living_room_0, kitchen_0, utility_room_0, living_room_1, bathroom_0, "
        "dining_room_0, corridor_0, storage_room_2, storage_room_0, storage_room_1."
    )
    assert obs["text"] == (
        f"Your task goal is: {goal}\n"
        f"The reachable rooms during the task are: {rooms}\n"
        "Action Feedback: None actions before.\n"
        "At Hand Object: None.\n"
        "Current Room: kitchen_0.\n"
        "Vision Input: "
    )
    assert obs["scene"].startswith("Visible objects: ") and obs["scene"].endswith(".")
    assert info["instruction"] == goal and info["episode_id"] == "test/172"
    assert info["objects"] == [f"{i}.bottle" for i in (1, 2, 3, 4)] + [
        "5.countertop",
        "6.refrigerator",
        "7.cabinet",
    ]
    assert info["rooms"][2] == "kitchen_0" and info["reward"] == 0.0
    assert info["task_success"] is False


def test_later_turns_echo_the_action_and_its_feedback():
    env, _, _ = start(172)
    obs, reward, term, trunc, info = env.step(reply("turn_left()"))
    assert obs["text"] == (
        'Action Feedback: The last action is `turn_left()`, the feedback is "Turned left successfully!".\n'
        "At Hand Object: None.\nCurrent Room: kitchen_0.\nVision Input: "
    )
    assert info["action_success"] and info["round"] == 1 and not (term or trunc)
    obs, *_, info = env.step("I will think first.")
    assert obs["text"].startswith(
        "Action Feedback: The last action is `None ACTION.`, the feedback is "
        "\"You should include 'ACTION: <the action code>' in your response!\".\n"
    )
    assert info["action_success"] is False and "failure_context" in info
    while env.sim.robot.held is None:
        env.step(reply(env.expert_action()))
    obs, *_ = env.step(reply("turn_left()"))
    held = env.sim.held_name()
    assert f"At Hand Object: {held}.\n" in obs["text"]


def test_failure_context_names_the_target():
    env, _, _ = start(172)
    *_, info = env.step(reply("grasp(6.refrigerator)"))
    ctx = info["failure_context"]
    assert ctx["held"] is None and ctx["robot_room"] == "kitchen_0"
    assert ctx["target"] == "6.refrigerator" and ctx["target_state"] == ["closed"]


def test_success_ends_the_episode_after_the_call_that_reaches_it():
    env, _, info = start(172)
    rewards = [info["reward"]]
    while True:
        obs, reward, term, trunc, info = env.step(reply(env.expert_action()))
        rewards.append(reward)
        if term or trunc:
            break
    assert term and not trunc and info["task_success"]
    assert info["stop_reason"] == "task completed successfully" and info["reward"] == 1.0
    assert rewards == sorted(rewards)
    with pytest.raises(RuntimeError):
        env.step(reply("turn_left()"))


def test_done_is_a_failure():
    env, _, _ = start(172)
    obs, reward, term, trunc, info = env.step(reply("done()"))
    assert term and info["stop_reason"] == "task failed" and not info["task_success"]
    assert info["round"] == 0  # OGS/main.py never runs done() in the env


def test_rule_c_four_identical_calls_with_equal_results():
    env, _, _ = start(172)
    for n in range(1, 4):
        *_, trunc, info = env.step(reply("grasp(6.refrigerator)"))
        assert not trunc and info["round"] == n
    *_, trunc, info = env.step(reply("grasp(6.refrigerator)"))
    assert trunc and info["stop_reason"] == "task limit reached"
    assert info["round"] == 3  # the fourth was not executed


def test_rule_c_needs_equal_results():
    env, _, _ = start(172)
    env.step(reply("raise_camera()"))  # ok
    env.step(reply("raise_camera()"))  # fails: highest
    env.step(reply("raise_camera()"))  # fails
    *_, trunc, info = env.step(reply("raise_camera()"))  # last 3 results: ok, no, no
    assert not trunc
    *_, trunc, info = env.step(reply("raise_camera()"))
    assert trunc and info["round"] == 4


def test_rule_d_six_identical_turns():
    env, _, _ = start(172)
    for _ in range(5):
        *_, trunc, info = env.step(reply("turn_left()"))
        assert not trunc
    *_, trunc, info = env.step(reply("turn_left()"))
    assert trunc and info["stop_reason"] == "task limit reached" and info["round"] == 5


def _idle(env: OmniGibsonEnv, n: int) -> dict:
    info: dict = {}
    for i in range(n):
        *_, term, trunc, info = env.step(reply("turn_left()" if i % 2 else "turn_right()"))
        if term or trunc:
            return info
    return info


def test_rule_b_thirty_calls_without_progress():
    env, _, _ = start(172)
    info = _idle(env, 40)
    assert info["stop_reason"] == "task limit reached" and info["round"] == 30


def test_rule_a_no_progress_for_ten_rounds_after_forty():
    env, _, _ = start(172)
    while env.potential() == 0.0:  # some progress, so rule (b) never applies
        env.step(reply(env.expert_action()))
    info = _idle(env, 60)
    assert info["stop_reason"] == "task limit reached" and info["round"] == 40


def test_the_last_round_does_not_count_a_success():
    # OGS/main.py: after the 100th call the loop ends and reports the limit without checking.
    probe, _, _ = start(172)
    calls = []
    while True:
        calls.append(probe.expert_action())
        *_, term, trunc, info = probe.step(reply(calls[-1]))
        if term or trunc:
            break
    env, _, _ = start(172, max_rounds=len(calls))
    for call in calls:
        *_, term, trunc, info = env.step(reply(call))
    assert trunc and not info["task_success"] and info["stop_reason"] == "task limit reached"
    assert info["potential"] == 1.0 and info["reward"] < 1.0


def test_reset_is_deterministic_per_seed():
    a = start(3, seed=5)[1]
    b = start(3, seed=5)[1]
    assert a == b
    env = OmniGibsonEnv()
    texts = {env.reset(seed=s, options={"episode_id": "test/3"})[0]["scene"] for s in range(10)}
    assert len(texts) > 1


def test_describe_and_render():
    env, _, _ = start(0, render_mode="ansi")
    assert env.describe().startswith("test/0: assembling_gift_baskets in Beechwood_0_int")
    assert "5.candle: on 17.table" in env.describe()
    assert env.render().endswith("Vision Input: ")


def _run_expert(seed: int) -> tuple[int, list[tuple[int, str | None]], int]:
    env = OmniGibsonEnv()
    won, lost, longest = 0, [], 0
    for i in range(181):
        env.reset(seed=seed, options={"episode_id": f"test/{i}"})
        while True:
            *_, term, trunc, info = env.step(reply(env.expert_action()))
            if term or trunc:
                break
        longest = max(longest, info["round"])
        if info["task_success"]:
            won += 1
        else:
            lost.append((i, info["stop_reason"]))
    return won, lost, longest


def test_expert_solves_every_task_quickly():
    begin = time.perf_counter()
    won, lost, longest = _run_expert(seed=0)
    assert won / 181 >= 0.90
    assert lost == []  # README: no task is known to fail
    assert longest < 100
    assert time.perf_counter() - begin < 30


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_expert_is_robust_to_the_scene_seed(seed):
    won, lost, _ = _run_expert(seed)
    assert won == 181, lost


def test_expert_recovers_from_injected_calls():
    env = OmniGibsonEnv()
    rng = random.Random(0)
    won = 0
    for i in range(0, 181, 4):
        obs, info = env.reset(seed=0, options={"episode_id": f"test/{i}"})
        known = {"objects": info["objects"], "rooms": info["rooms"]}
        while True:
            call = env.expert_action()
            if rng.random() < 0.2:
                call = random_call("omnigibson", known, rng)
                if call == "done()":
                    call = "turn_left()"
            *_, term, trunc, info = env.step(reply(call))
            if term or trunc:
                break
        won += info["task_success"]
    assert won / len(range(0, 181, 4)) >= 0.7


def test_random_calls_rarely_succeed():
    env = OmniGibsonEnv()
    rng = random.Random(0)
    won = 0
    for i in range(181):
        obs, info = env.reset(seed=0, options={"episode_id": f"test/{i}"})
        known = {"objects": info["objects"], "rooms": info["rooms"]}
        while True:
            call = random_call("omnigibson", known, rng)
            *_, term, trunc, info = env.step(reply(call))
            if term or trunc:
                break
        won += info["task_success"]
    assert won / 181 < 0.10


def test_passes_the_gymnasium_env_checker():
    from gymnasium.utils.env_checker import check_env

    check_env(OmniGibsonEnv(), skip_render_check=True)


def test_expert_puts_down_what_no_goal_needs():
    env, _, _ = start(0)  # assembling_gift_baskets: 9-12.cookie are not in the goal
    while env.sim.robot.held is None:
        call = env.expert_action()
        if call.startswith("grasp("):
            call = "grasp(9.cookie)"
        env.step(reply(call))
    assert env.sim.held_name() == "9.cookie"
    assert env.expert_action() == "put_on_top(9.cookie, 17.table)"
    while True:
        *_, term, trunc, info = env.step(reply(env.expert_action()))
        if term or trunc:
            break
    assert info["task_success"]
