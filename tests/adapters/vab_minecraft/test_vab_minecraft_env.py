"""`VAB-Minecraft-v0`: the gymnasium API, episode control, the expert and a random baseline."""

from __future__ import annotations

import random

import pytest
from gymnasium.utils.env_checker import check_env

from agent_runtime.adapters.vab_minecraft.env import MinecraftEnv
from agent_runtime.adapters.vab_minecraft.expert import expert_action

calls = pytest.importorskip("agent_runtime.formats.vab.calls")

UNREACHABLE = {"cake"}  # 3 milk buckets in one slot: milk buckets do not stack (README)


def reply(action: str) -> str:
    return f"OBSERVATION: a plains biome.\nTHOUGHT: next step.\nACTION: {action}"


@pytest.fixture(scope="module")
def env() -> MinecraftEnv:
    return MinecraftEnv()


def run(env: MinecraftEnv, episode: int, policy, seed: int = 0) -> dict:
    env.reset(seed=seed, options={"episode_id": f"test/{episode}"})
    while True:
        _, _, terminated, truncated, info = env.step(reply(policy()))
        if terminated or truncated:
            return info


def test_reset_observation_and_info(env):
    obs, info = env.reset(seed=0, options={"episode_id": "test/6"})
    assert obs["text"].startswith(
        "Your task is to get a stone_crafting_materials in your inventory.\nFeedback on the Action: No action before.\n"
    )
    assert obs["text"].endswith("\nVision Input: ")
    assert "plains" in obs["scene"]
    assert (
        info["instruction"] == "Your task is to get a stone_crafting_materials in your inventory."
    )
    assert (info["episode_id"], info["split"], info["group"], info["task"]) == (
        "test/6",
        "test",
        "food",
        "stone_crafting_materials",
    )
    assert (
        info["functions"] == "minecraft" and info["reward"] == 0.0 and info["task_success"] is False
    )
    assert info["items"] == sorted(info["items"]) and {
        "stick",
        "planks",
        "oak_log",
        "iron_pickaxe",
    } <= set(info["items"])
    with pytest.raises(ValueError):
        env.reset(options={"episode_id": "test/116"})


def test_check_env_passes():
    check_env(MinecraftEnv(), skip_render_check=True)


def test_step_info_and_feedback_line(env):
    env.reset(seed=0, options={"episode_id": "test/13"})
    obs, reward, terminated, truncated, info = env.step(
        reply('execute("chop down the tree", "oak_log", 1)')
    )
    assert obs["text"].startswith(
        'Feedback on the Action: Your last action "execute("chop down the tree", "oak_log", 1)" has been executed. Your subgoal has been successfully completed by the executor.\nYour Inventory: Now your inventory has 1 oak_log.\n'
    )
    assert (terminated, truncated, reward) == (False, False, 0.0)
    assert (
        info["action"] == 'execute("chop down the tree", "oak_log", 1)' and info["action_success"]
    )
    assert (
        info["stop_reason"] is None and info["round"] == 1 and info["executor"]["source"] == "tree"
    )
    obs, _, _, _, info = env.step(reply('craft("iron_pickaxe")'))
    assert obs["text"].startswith(
        'Feedback on the Action: Your last action "craft("iron_pickaxe")" can not be executed. Not enough materials for 1 iron_pickaxe.\n'
    )
    assert (
        info["failure_context"]["inventory"] == {"oak_log": 1}
        and info["failure_context"]["equipped"] == "oak_log"
    )


@pytest.mark.parametrize(
    "text, message",
    [
        ("I will craft.", 'Error: Invalid output. You should include "ACTION" in your output.'),
        (
            "ACTION: jump",
            "Error: Invalid action. Please use the format of python function: func(args).",
        ),
        (
            "ACTION: jump()",
            "Error: Invalid function. Please use one of the following functions: `craft`, `smelt`, `equip`, `teleport_to_spawn`, `look_up`, or `execute`.",
        ),
        ("ACTION: craft()", "Error: `craft` function takes at least one argument."),
        (
            'ACTION: craft("stick", many)',
            "Error: the second argument of `craft` function must be an integer.",
        ),
        (
            'ACTION: smelt("glass", 0)',
            "Error: the second argument of `smelt` function must be an integer greater than 0.",
        ),
        ('ACTION: craft("stick", 1, 2)', "Error: `craft` function takes 1 or 2 arguments."),
        ('ACTION: equip("a", "b")', "Error: `equip` function takes exactly 1 argument."),
        ('ACTION: look_up("a", "b")', "Error: `look_up` function takes exactly 1 argument."),
        (
            'ACTION: teleport_to_spawn("home")',
            "Error: `teleport_to_spawn` function takes no argument.",
        ),
        (
            'ACTION: execute("dig down", "dirt")',
            "Error: the `execute` function takes 1 or 3 arguments. And the second argument must be a string.",
        ),
        (
            'ACTION: execute("dig down", "dirt", lots)',
            "Error: the third argument of `execute` function must be an integer.",
        ),
        (
            "ACTION: execute(dig down)",
            "Error: the `prompt` and `goal_item` argument in `execute` function must be string.",
        ),
        (
            'ACTION: execute("craft a table", "crafting_table", 1)',
            "Error: You cannot use `execute` to craft items. Use `craft` instead.",
        ),
        ('ACTION: equip("diamond_axe")', "Can not find diamond_axe in inventory."),
    ],
)
def test_rejected_calls_are_not_executed(env, text, message):
    env.reset(seed=0, options={"episode_id": "test/13"})
    obs, _, _, _, info = env.step(text)
    assert info["feedback"] == message and not info["action_success"]
    assert " can not be executed. " + message + "\n" in obs["text"]


def test_terminate_ends_as_task_failed(env):
    env.reset(seed=0, options={"episode_id": "test/13"})
    _, _, terminated, truncated, info = env.step(reply('execute("terminate")'))
    assert (terminated, truncated, info["stop_reason"], info["task_success"]) == (
        True,
        False,
        "task failed",
        False,
    )
    with pytest.raises(RuntimeError):
        env.step(reply('look_up("stick")'))


def test_fifteen_failures_in_a_row(env):
    env.reset(seed=0, options={"episode_id": "test/13"})
    for n in range(1, 20):
        _, _, _, truncated, info = env.step(reply(f'equip("thing_{n}")'))
    # 20 results (the first turn is one success) with the last 15 failed.
    assert truncated and info["round"] == 19 and info["stop_reason"] == "agent invalid action"


def test_fifteen_identical_actions(env):
    env.reset(seed=0, options={"episode_id": "test/13"})
    for _ in range(19):
        _, _, _, truncated, info = env.step(reply('look_up("stick")'))
    assert truncated and info["round"] == 19 and info["stop_reason"] == "task limit reached"


def test_stuck_for_thirty_rounds(env):
    env.reset(seed=0, options={"episode_id": "test/13"})
    items = ["stick", "planks", "torch", "glass"]
    for n in range(39):
        _, _, _, truncated, info = env.step(reply(f'look_up("{items[n % 4]}")'))
        if truncated:
            break
    assert info["round"] == 39 and info["stop_reason"] == "task limit reached"


def test_round_limit_and_the_unchecked_last_action():
    env = MinecraftEnv(max_rounds=3)
    env.reset(seed=0, options={"episode_id": "test/14"})  # planks
    env.step(reply('execute("chop down the tree", "oak_log", 1)'))
    env.step(reply('look_up("planks")'))
    _, _, terminated, truncated, info = env.step(reply('craft("oak_planks", 4)'))
    # The round loop ends before success is checked again (MCS/main.py).
    assert (terminated, truncated, info["stop_reason"], info["task_success"]) == (
        False,
        True,
        "task limit reached",
        False,
    )


def test_success_ends_the_step_that_reaches_it(env):
    env.reset(seed=0, options={"episode_id": "test/13"})  # stick; planks is a reward item
    env.step(reply('execute("chop down the tree", "oak_log", 1)'))
    _, reward, terminated, _, info = env.step(reply('craft("oak_planks", 4)'))
    assert not terminated and reward == info["reward"] == info["reward_gained"] == 0.25
    _, reward, terminated, _, info = env.step(reply('craft("stick", 1)'))
    assert (
        terminated and info["task_success"] and info["stop_reason"] == "task completed successfully"
    )
    # The step reward is the monitor reward so far; the target itself scores nothing.
    assert reward == info["reward"] == 0.25 and info["reward_gained"] == 0.0


def test_expert_solves_the_tasks(env):
    results = {}
    for episode in range(116):
        info = run(env, episode, env.expert_action)
        results[env.task.name] = info["task_success"]
    failed = {name for name, ok in results.items() if not ok}
    assert failed == UNREACHABLE
    assert sum(results.values()) / 116 >= 0.90


def test_expert_recovers_from_injected_random_calls(env):
    rng = random.Random(7)
    items = env.reset(seed=1, options={"episode_id": "test/0"})[1]["items"]
    ok = 0
    for episode in range(0, 116, 3):

        def policy() -> str:
            return random_call(rng, items) if rng.random() < 0.3 else env.expert_action()

        ok += run(env, episode, policy, seed=1)["task_success"]
    assert ok / len(range(0, 116, 3)) >= 0.9


def random_call(rng: random.Random, items: list[str]) -> str:
    name = rng.choice(["craft", "smelt", "equip", "teleport_to_spawn", "look_up", "execute"])
    item = rng.choice(items)
    if name in ("craft", "smelt"):
        return f'{name}("{item}", {rng.randint(1, 8)})'
    if name in ("equip", "look_up"):
        return f'{name}("{item}")'
    if name == "teleport_to_spawn":
        return "teleport_to_spawn()"
    prompt = rng.choice(
        ["chop down the tree", "dig down", "kill sheep", "break a flower", "find a river"]
    )
    return (
        f'execute("{prompt}", "{item}", {rng.randint(1, 8)})'
        if rng.random() < 0.5
        else f'execute("{prompt}")'
    )


def test_random_calls_rarely_succeed(env):
    rng = random.Random(0)
    items = env.reset(seed=0, options={"episode_id": "test/0"})[1]["items"]
    ok = sum(run(env, e, lambda: random_call(rng, items))["task_success"] for e in range(116))
    assert ok / 116 < 0.10


def test_episodes_are_deterministic_per_seed(env):
    def trace(seed: int | None) -> list[str]:
        env.reset(seed=seed, options={"episode_id": "test/52"})
        out = []
        while True:
            action = env.expert_action()
            obs, _, terminated, truncated, _ = env.step(reply(action))
            out.append(obs["text"])
            if terminated or truncated:
                return out

    assert trace(3) == trace(3)
    assert trace(3) != trace(4)
    assert trace(None) == trace(0)  # without a seed: the env's base_seed


def test_expert_action_is_a_call_string(env):
    env.reset(seed=0, options={"episode_id": "test/17"})
    assert (
        env.expert_action()
        == expert_action(env.state, env.data)
        == 'execute("chop down the tree", "oak_log", 3)'
    )
    assert env.describe().startswith("VAB-Minecraft test/17 (wooden_pickaxe): ")
