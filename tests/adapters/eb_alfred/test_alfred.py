from __future__ import annotations

import hashlib
import json
import re
import subprocess
import sys

import gymnasium
import pytest
from gymnasium.utils.env_checker import check_env

import agent_runtime.adapters  # noqa: F401
from agent_runtime.adapters.eb_alfred.data import load_data
from agent_runtime.adapters.eb_alfred.env import env_feedback
from agent_runtime.adapters.eb_alfred.expert import expert_plan
from agent_runtime.adapters.eb_alfred.goals import goal_conditions
from agent_runtime.adapters.eb_alfred.replay import replay_high_pddl
from agent_runtime.adapters.eb_alfred.scene import Obj, Scene, _names_and_extras, build_scene
from agent_runtime.adapters.eb_alfred.sim import AlfredSim, AlfState
from tests.conftest import REPO

DATA = load_data()
GLOBAL = DATA.global_actions


def test_global_action_space_anchors():
    assert len(GLOBAL) == 162
    anchors = {
        18: "find a DiningTable",
        22: "find a Apple",
        34: "find a Knife",
        38: "find a Microwave",
        39: "find a CounterTop",
        48: "find a Cabinet",
        57: "find a AlarmClock",
        63: "find a DeskLamp",
        78: "find a Fridge",
        79: "find a Sink",
        98: "pick up the AlarmClock",
        107: "pick up the Apple",
        127: "pick up the Knife",
        133: "put down the object in hand",
        134: "drop the object in hand",
        135: "open the Safe",
        139: "open the Fridge",
        143: "open the Microwave",
        145: "open the Cabinet",
        147: "open the Drawer",
        149: "turn on the Microwave",
        151: "turn on the DeskLamp",
        155: "turn on the Faucet",
        156: "turn off the Faucet",
        160: "slice the Apple",
        161: "slice the Bread",
    }
    for i, name in anchors.items():
        assert GLOBAL[i] == name


def test_every_example_pair_matches_the_global_list():
    pattern = re.compile(r'"action_id": (\d+), "action_name": "([^"]+)"')
    pairs = []
    for f in ("alfred_examples.json", "alfred_long_horizon_examples.json"):
        for example in json.loads((REPO / "prompts" / "eb_alfred" / f).read_text()):
            pairs += [(int(i), n) for i, n in pattern.findall(example)]
    assert len(pairs) == 239
    assert all(GLOBAL[i] == n for i, n in pairs)


def _prompt(*args: str) -> bytes:
    code = (
        "import sys; from agent_runtime.cli import prompt_main; sys.exit(prompt_main(sys.argv[1:]))"
    )
    proc = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, check=True)
    return proc.stdout


def test_alfred_prompt_vectors(tmp_path):
    instr = "Rinse off a ladle and move it to the table."
    first = _prompt("--env", "alfred", "--actions", "global", "--instruction", instr)
    assert len(first.decode()) == 18843
    assert (
        hashlib.sha256(first).hexdigest()
        == "8d674df8b1ec942d566649b0f728e561305fd571482b6c497617459ce6251e0f"
    )
    history = tmp_path / "h.json"
    history.write_text(
        json.dumps(
            [
                {"action_id": 64, "feedback": "Last action executed successfully."},
                {
                    "action_id": 109,
                    "feedback": "Last action is invalid. Robot is currently holding Ladle",
                },
            ]
        )
    )
    replan = _prompt(
        "--env", "alfred", "--actions", "global", "--instruction", instr, "--history", str(history)
    )
    assert len(replan.decode()) == 19389
    assert (
        hashlib.sha256(replan).hexdigest()
        == "b4d3680d2f62ce0169063b9bf1dd279a27c20a2a72f449ac08a3aecdd27d9556"
    )


def test_alfred_system_prompt_file_is_the_harness_string():
    raw = (REPO / "prompts" / "eb_alfred" / "system_prompt.txt").read_text()
    harness = (
        raw.replace("{max_action_id}", "{}")
        .replace("{action_list}", "{}")
        .replace("{examples}", "{}")
    )
    assert len(harness) == 2842 and hashlib.sha256(harness.encode()).hexdigest().startswith(
        "dec2f3ed"
    )


def test_long_horizon_uses_its_own_examples():
    from agent_runtime.actions import ActionSpace
    from agent_runtime.formats.eb.prompting import EBPromptBuilder

    actions = ActionSpace.of(GLOBAL)
    base = EBPromptBuilder("eb_alfred", split="base").render_text("x", actions)
    long = EBPromptBuilder("eb_alfred", split="long_horizon").render_text("x", actions)
    assert (
        base.count("## Task Execution Example") == 10
        and long.count("## Task Execution Example") == 7
    )


# -- a hand-built scene for the skill rules ---------------------------------------------------------
def mini() -> AlfredSim:
    objs = [
        Obj("CounterTop|+00.00|+00.90|+00.00", "CounterTop", (0.0, 0.9, 0.0), receptacle=True),
        Obj(
            "Cabinet|+00.00|+00.40|+00.00",
            "Cabinet",
            (0.0, 0.4, 0.0),
            receptacle=True,
            openable=True,
        ),
        Obj(
            "Cabinet|+05.00|+00.40|+00.00",
            "Cabinet",
            (5.0, 0.4, 0.0),
            receptacle=True,
            openable=True,
        ),
        Obj(
            "Fridge|+03.00|+00.00|+00.00", "Fridge", (3.0, 0.0, 0.0), receptacle=True, openable=True
        ),
        Obj(
            "Microwave|+06.00|+00.90|+00.00",
            "Microwave",
            (6.0, 0.9, 0.0),
            receptacle=True,
            openable=True,
            toggleable=True,
        ),
        Obj("Sink|+09.00|+00.90|+00.00", "Sink", (9.0, 0.9, 0.0)),
        Obj("Sink|+09.00|+00.90|+00.00|SinkBasin", "SinkBasin", (9.0, 0.9, 0.0), receptacle=True),
        Obj("Faucet|+09.00|+01.10|+00.20", "Faucet", (9.0, 1.1, 0.2), toggleable=True),
        Obj(
            "Apple|+00.10|+00.95|+00.00",
            "Apple",
            (0.1, 0.95, 0.0),
            pickupable=True,
            sliceable=True,
            parent="CounterTop|+00.00|+00.90|+00.00",
        ),
        Obj(
            "Knife|-00.10|+00.95|+00.00",
            "Knife",
            (-0.1, 0.95, 0.0),
            pickupable=True,
            parent="CounterTop|+00.00|+00.90|+00.00",
        ),
        Obj(
            "Mug|+00.00|+00.30|+00.00",
            "Mug",
            (0.0, 0.3, 0.0),
            pickupable=True,
            receptacle=True,
            parent="Cabinet|+00.00|+00.40|+00.00",
        ),
        Obj("Egg|+12.00|+00.00|+00.00", "Egg", (12.0, 0.0, 0.0), pickupable=True),
    ]
    scene = Scene({o.oid: o for o in sorted(objs, key=lambda o: o.oid)})
    _names_and_extras(DATA, scene)
    return AlfredSim(DATA, AlfState(scene))


def feedback(sim: AlfredSim, action: str) -> str:
    return env_feedback(sim.step(action), sim)


def test_multi_instance_names_and_extras():
    sim = mini()
    assert sim.s.scene.name_to_id == {
        "Cabinet": "Cabinet|+00.00|+00.40|+00.00",
        "Cabinet_2": "Cabinet|+05.00|+00.40|+00.00",
    }
    assert sim.s.scene.extra_actions == [
        "find a Cabinet_2",
        "open the Cabinet_2",
        "close the Cabinet_2",
    ]


def test_extras_sort_lexicographically():
    objs = [
        Obj(
            f"Cabinet|+{i:05.2f}|+00.40|+00.00",
            "Cabinet",
            (float(i), 0.4, 0.0),
            receptacle=True,
            openable=True,
        )
        for i in range(11)
    ]
    objs += [
        Obj(f"Apple|+{i:05.2f}|+00.90|+00.00", "Apple", (float(i), 0.9, 0.0), pickupable=True)
        for i in range(2)
    ]
    scene = Scene({o.oid: o for o in sorted(objs, key=lambda o: o.oid)})
    _names_and_extras(DATA, scene)
    finds = [a for a in scene.extra_actions if a.startswith("find a Cabinet")]
    assert finds[:3] == ["find a Cabinet_10", "find a Cabinet_11", "find a Cabinet_2"]
    assert scene.extra_actions[len(finds)] == "open the Cabinet_10"
    assert scene.extra_actions[-1] == "find a Apple_2"


def test_find_and_pick_rules_and_messages():
    sim = mini()
    assert (
        feedback(sim, "find a Bread")
        == "Last action is invalid. Cannot find Bread. This object may not exist in this scene. Try to explore other instances instead."
    )
    assert (
        feedback(sim, "pick up the Bread")
        == "Last action is invalid. Cannot find Bread to pick up. Find the object before picking up it"
    )
    # far away and on the floor: THOR's pickup fails with the empty-hand message
    assert (
        feedback(sim, "pick up the Egg")
        == "Last action is invalid. Robot is not holding any object"
    )
    assert feedback(sim, "find a Apple") == "Last action executed successfully."
    # the mug is in the closed cabinet: the objectId is rewritten to the instance name
    assert (
        feedback(sim, "pick up the Mug")
        == "Last action is invalid. Mug is not visible because it is in Cabinet. Go there to pick the object instead."
    )
    assert feedback(sim, "pick up the Apple") == "Last action executed successfully."
    assert (
        feedback(sim, "pick up the Knife")
        == "Last action is invalid. Robot is currently holding Apple"
    )


def test_put_and_drop_rules_and_messages():
    sim = mini()
    assert (
        feedback(sim, "drop the object in hand")
        == "Last action is invalid. Robot is not holding any object"
    )
    sim.step("find a Apple")
    sim.step("pick up the Apple")
    sim.step("find a Knife")  # not a receptacle: the put finds no receptacle
    assert (
        feedback(sim, "put down the object in hand")
        == "Last action is invalid. Putting the object on Knife failed. First check whether the receptacle is open or not. Also try other instances of the receptacle"
    )
    sim.step("find a Fridge")
    # PutObject into the closed fridge fails, but put's last attempt (a basin lookup for a
    # non-sink name, thor_connector.py:398-410) finds nothing: its "whether" message stands.
    assert (
        feedback(sim, "put down the object in hand")
        == "Last action is invalid. Putting the object on Fridge failed. First check whether the receptacle is open or not. Also try other instances of the receptacle"
    )
    sim.step("find a Fridge")
    assert feedback(sim, "put down the object in hand").endswith(
        "Also try other instances of the receptacle"
    )
    sim.step("find a Fridge")
    # the third failed put on the same receptacle drops the object (put_count_dict is never reset)
    assert feedback(sim, "put down the object in hand").endswith(
        ". The robot dropped the object instead."
    )
    assert sim.s.holding is None
    sim.step("find a Apple")
    sim.step("pick up the Apple")
    sim.step("find a Fridge")
    assert feedback(sim, "open the Fridge") == "Last action executed successfully."
    assert (
        feedback(sim, "put down the object in hand") == "Last action executed successfully."
    )  # open keeps the target
    assert sim.s.objs["Apple|+00.10|+00.95|+00.00"].parent == "Fridge|+03.00|+00.00|+00.00"


def test_put_after_another_action_is_a_drop():
    sim = mini()
    sim.step("find a Apple")
    sim.step("pick up the Apple")
    sim.step("find a CounterTop")
    sim.step("turn on the Faucet")  # any action but put/open clears the current receptacle
    assert sim.step("put down the object in hand") == ""
    assert sim.s.objs["Apple|+00.10|+00.95|+00.00"].parent is None


def test_open_close_toggle_slice_messages():
    sim = mini()
    assert (
        feedback(sim, "open the Safe")
        == "Last action is invalid. Cannot find Safe to open. Find the object before opening it"
    )
    assert feedback(sim, "close the Safe") == "Last action is invalid. Cannot find Safe to close"
    assert (
        feedback(sim, "open the Fridge") == "Last action is invalid. Open action failed."
    )  # not near
    sim.step("find a Fridge")
    assert (
        feedback(sim, "close the Fridge")
        == "Last action is invalid. Close action failed. The Fridge is already closed"
    )
    sim.step("open the Fridge")
    assert (
        feedback(sim, "open the Fridge")
        == "Last action is invalid. Open action failed. The Fridge is already open"
    )
    assert (
        feedback(sim, "turn on the DeskLamp")
        == "Last action is invalid. Cannot find Desklamp to turn on"
    )
    assert (
        feedback(sim, "turn off the DeskLamp")
        == "Last action is invalid. Cannot find Desklamp to turn off"
    )
    assert (
        feedback(sim, "turn on the Faucet") == "Last action is invalid. Turn on action failed"
    )  # far
    assert feedback(sim, "slice the Bread") == "Last action is invalid. Cannot find Bread to slice"
    sim.step("find a Apple")
    assert (
        feedback(sim, "slice the Apple") == "Last action is invalid. Slice action failed"
    )  # no knife
    sim.step("pick up the Knife")
    sim.step("find a Apple")
    assert feedback(sim, "slice the Apple") == "Last action executed successfully."
    slices = [o for o in sim.s.objs.values() if o.is_slice]
    assert slices and all("AppleSliced" in o.oid for o in slices) and sim.s.sliced
    assert "Apple|+00.10|+00.95|+00.00" not in sim.s.objs


def test_heat_cool_clean_bookkeeping():
    sim = mini()
    apple = "Apple|+00.10|+00.95|+00.00"
    for a in [
        "find a Apple",
        "pick up the Apple",
        "find a Microwave",
        "open the Microwave",
        "put down the object in hand",
        "close the Microwave",
        "turn on the Microwave",
    ]:
        assert sim.step(a) == "", a
    assert apple in sim.s.heated
    for a in [
        "turn off the Microwave",
        "open the Microwave",
        "pick up the Apple",
        "find a Fridge",
        "open the Fridge",
        "put down the object in hand",
        "close the Fridge",
    ]:
        assert sim.step(a) == "", a
    assert apple in sim.s.cooled
    for a in [
        "open the Fridge",
        "pick up the Apple",
        "find a Sink",
        "put down the object in hand",
        "turn on the Faucet",
    ]:
        assert sim.step(a) == "", a
    assert apple in sim.s.cleaned and sim.s.objs[apple].parent.endswith("SinkBasin")


def _goal_state(task: str, params: dict) -> tuple[AlfredSim, dict]:
    return mini(), {
        "mrecep_target": "",
        "object_sliced": False,
        "parent_target": "",
        "toggle_target": "",
        **params,
    }


def test_goal_checks_by_task_type():
    sim, p = _goal_state(
        "pick_and_place_simple", {"object_target": "Apple", "parent_target": "Fridge"}
    )
    assert goal_conditions(sim, "pick_and_place_simple", p) == (0, 1)
    sim.s.objs["Apple|+00.10|+00.95|+00.00"].parent = "Fridge|+03.00|+00.00|+00.00"
    assert goal_conditions(sim, "pick_and_place_simple", p) == (1, 1)
    sim, p = _goal_state(
        "x", {"object_target": "Apple", "parent_target": "CounterTop", "object_sliced": True}
    )
    assert goal_conditions(sim, "pick_two_obj_and_place", p) == (0, 4)
    sim, p = _goal_state("x", {"object_target": "Apple", "parent_target": "Fridge"})
    sim.s.heated.add("Apple|+00.10|+00.95|+00.00")
    assert goal_conditions(sim, "pick_heat_then_place_in_recep", p) == (1, 3)
    sim.s.objs["Apple|+00.10|+00.95|+00.00"].parent = "Fridge|+03.00|+00.00|+00.00"
    assert goal_conditions(sim, "pick_heat_then_place_in_recep", p) == (3, 3)
    assert goal_conditions(sim, "pick_cool_then_place_in_recep", p) == (1, 3)
    sim, p = _goal_state(
        "x", {"object_target": "Apple", "mrecep_target": "Mug", "parent_target": "CounterTop"}
    )
    sim.s.objs["Apple|+00.10|+00.95|+00.00"].parent = "Mug|+00.00|+00.30|+00.00"
    assert goal_conditions(sim, "pick_and_place_with_movable_recep", p) == (1, 3)
    sim.s.objs["Mug|+00.00|+00.30|+00.00"].parent = "CounterTop|+00.00|+00.90|+00.00"
    assert goal_conditions(sim, "pick_and_place_with_movable_recep", p) == (3, 3)
    sim, p = _goal_state("x", {"object_target": "Apple", "toggle_target": "Faucet"})
    sim.step("find a Apple")
    sim.step("pick up the Apple")
    assert goal_conditions(sim, "look_at_obj_in_light", p) == (1, 2)


def test_check_env_and_varying_action_space():
    env = gymnasium.make("EB-Alfred-v0").unwrapped
    check_env(env, skip_render_check=True)
    _, a = env.reset(options={"episode_id": "base/0"})
    _, b = env.reset(options={"episode_id": "long_horizon/0"})
    assert a["actions"][:162] == b["actions"][:162] == GLOBAL
    assert len(a["actions"]) != len(b["actions"]) and env.action_space.n == len(b["actions"])
    with pytest.raises(ValueError):
        env.reset(options={"episode_id": "base/50"})


EPISODES = [
    (s, i)
    for s in (
        "base",
        "common_sense",
        "complex_instruction",
        "spatial",
        "visual_appearance",
        "long_horizon",
    )
    for i in range(50)
]


@pytest.mark.slow
def test_all_300_episodes_solved_by_the_expert_and_by_the_records_own_plan():
    expert_fail, replay_fail = [], []
    for split, i in EPISODES:
        row = DATA.raw["splits"][split][i]
        trial = DATA.trial(row["trial"])
        scene = build_scene(DATA, row["trial"])
        state = AlfState(scene)
        sim = AlfredSim(DATA, state.copy())
        assert (
            goal_conditions(sim, trial["task_type"], trial["pddl_params"])[0]
            < goal_conditions(sim, trial["task_type"], trial["pddl_params"])[1]
        )
        plan = expert_plan(
            DATA, state, trial["task_type"], trial["pddl_params"], GLOBAL + scene.extra_actions
        )
        for action in plan:
            assert sim.step(action) == "", (split, i, action)
        got, total = goal_conditions(sim, trial["task_type"], trial["pddl_params"])
        if got != total or len(plan) > 30:
            expert_fail.append((split, i))
        replayed = AlfredSim(DATA, state.copy())
        replay_high_pddl(replayed, trial["high_pddl"])
        got, total = goal_conditions(replayed, trial["task_type"], trial["pddl_params"])
        if got != total:
            replay_fail.append((split, i))
    assert expert_fail == [] and replay_fail == []


def test_real_alfred_wrapper_refreshes_actions_per_episode():
    from agent_runtime.adapters.eb_alfred.real import RealAlfredEnv

    class FakeEBAlfEnv:
        def __init__(self, eval_set, **kw):
            self.language_skill_set = GLOBAL
            self.episode_language_instruction = ""
            self.n = 0

        def reset(self):
            self.n += 1
            self.language_skill_set = GLOBAL + [f"find a Cabinet_{k}" for k in range(2, 2 + self.n)]
            self.episode_language_instruction = f"task {self.n}"
            return {"head_rgb": None}

        def step(self, action):
            return (
                {"head_rgb": None},
                0.0,
                False,
                {"env_feedback": "Last action executed successfully.", "last_action_success": 1.0},
            )

    env = RealAlfredEnv(env_factory=FakeEBAlfEnv, encode_image=lambda f: None)
    _, one = env.reset()
    _, two = env.reset()
    assert (
        len(one["actions"]) == 163 and len(two["actions"]) == 164 and two["instruction"] == "task 2"
    )
