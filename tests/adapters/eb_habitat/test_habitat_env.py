from __future__ import annotations

import re

import gymnasium
import pytest
from gymnasium.utils.env_checker import check_env

import agent_runtime.adapters  # noqa: F401  (registers the ids)
from agent_runtime.adapters.eb_habitat.data import load_data
from agent_runtime.adapters.eb_habitat.episodes import SPLITS, generate_episode
from agent_runtime.adapters.eb_habitat.expert import expert_plan
from agent_runtime.adapters.eb_habitat.goals import evaluate
from agent_runtime.adapters.eb_habitat.sim import HabState, SimOptions, apply_action

DATA = load_data()
ID = {a.name: a.action_id for a in DATA.actions}
SOFA = "receptacle_aabb_Sofa_frl_apartment_sofa"
TABLE1 = "receptacle_aabb_Tbl1_Top1_frl_apartment_table_01"
LEFT_DRAWER = "receptacle_aabb_drawer_left_top_frl_apartment_kitchen_counter"
FRIDGE_IN = "receptacle_aabb_middle_topfrl_apartment_refrigerator"


def test_action_list_matches_the_reference_table():
    names = DATA.action_names
    assert len(names) == 70
    assert names[:5] == [
        "navigate to the cabinet 7",
        "navigate to the cabinet 6",
        "navigate to the cabinet 5",
        "navigate to the cabinet 4",
        "navigate to the refrigerator push point",
    ]
    assert names[11] == "navigate to the left counter in the kitchen"
    assert (
        names[16] == "pick up the ball"
        and names[47] == "pick up the toy airplane"
        and names[48] == "pick up the wrench"
    )
    assert (
        names[50] == "place at the table 1"
        and names[56] == "place at the sofa"
        and names[57] == "place at the refrigerator"
    )
    assert names[60:62] == ["open the refrigerator", "close the refrigerator"]
    assert names[62] == "open the cabinet 7" and names[69] == "close the cabinet 4"


def test_in_context_example_ids_agree_with_the_action_list():
    from agent_runtime.resources import read_json

    # The examples are hand-written python reprs with typos, so read the pairs with a pattern.
    pattern = re.compile(r"'action_id': (\d+), '(?:action_name|action_description)': '([^']*)'")
    pairs = []
    for example in read_json("agent_runtime.prompts", "eb_habitat/habitat_examples.json"):
        pairs += [(int(i), n) for i, n in pattern.findall(example)]
    assert len(pairs) == 55
    mismatches = [(i, n) for i, n in pairs if DATA.action_names[i] != n]
    # ENV_REFERENCE §3.1: 54 of the 55 pairs match; the one miss is the example typo at id 11.
    assert set(mismatches) == {(11, "navigate to the table 1")}


def test_check_env_passes():
    env = gymnasium.make("EB-Habitat-v0")
    check_env(env.unwrapped, skip_render_check=True)


def _state(**kw) -> HabState:
    s = HabState(cab_open={c: False for c in DATA.cabinets})
    for k, v in kw.items():
        setattr(s, k, v)
    return s


def step(state: HabState, name: str, options: SimOptions | None = None) -> tuple[bool, str]:
    return apply_action(state, DATA, DATA.actions[ID[name]], options or SimOptions())


def test_feedback_strings_for_every_rule():
    s = _state(obj_loc={"apple": SOFA, "bowl": TABLE1}, obj_cat={"apple": "apple", "bowl": "bowl"})
    assert step(s, "pick up the apple") == (
        False,
        "Last action is invalid. Robot cannot pick any object that is not near the robot. Navigate to other place to find the object.",
    )
    assert step(s, "place at the sofa") == (
        False,
        "Last action is invalid. Robot cannot place any object when not holding something. Please pick the object before place it.",
    )
    assert step(s, "navigate to the sofa") == (True, "Last action executed successfully.")
    assert step(s, "pick up the bowl")[0] is False  # the bowl is on table 1
    assert step(s, "pick up the apple") == (
        True,
        "Last action executed successfully and you are holding apple.",
    )
    assert step(s, "pick up the apple") == (
        False,
        "Last action is invalid. Robot cannot pick any object when holding something. Please place the object before picking something.",
    )
    assert step(s, "place at the table 1") == (
        False,
        "Last action is invalid. Robot cannot place any object that is not near the robot. Navigate to other place to find the object.",
    )
    step(s, "navigate to the table 1")
    assert step(s, "place at the table 1") == (
        True,
        "Last action executed successfully and you are holding nothing.",
    )
    assert s.obj_loc["apple"] == TABLE1
    assert step(s, "open the refrigerator") == (
        False,
        "Last action is invalid. Check whether the receptacle is already open or the robot is not near the receptacle.",
    )
    step(s, "navigate to the refrigerator push point")
    assert step(s, "open the refrigerator") == (
        True,
        "Last action executed successfully and now refrigerator is open.",
    )
    assert step(s, "open the refrigerator")[0] is False
    assert step(s, "close the refrigerator") == (
        True,
        "Last action executed successfully and now refrigerator is closed.",
    )
    assert step(s, "close the refrigerator") == (
        False,
        "Last action is invalid. Check whether the receptacle is already closed or the robot is not near the receptacle.",
    )


def test_cabinet_feedback_quirk_and_its_fix():
    s = _state()
    assert step(s, "open the cabinet 7")[0] is False
    step(s, "navigate to the cabinet 7")
    assert step(s, "open the cabinet 7") == (
        True,
        "Last action executed successfully and now cabinet push is open.",
    )
    assert step(s, "close the cabinet 7") == (
        True,
        "Last action executed successfully and now cabinet push is closed.",
    )
    fixed = SimOptions(cabinet_push_quirk=False)
    assert step(s, "open the cabinet 7", fixed) == (
        True,
        "Last action executed successfully and now cabinet 7 is open.",
    )


def test_closed_drawer_blocks_pick_but_closed_fridge_does_not():
    s = _state(obj_loc={"mug": LEFT_DRAWER, "lid": FRIDGE_IN}, obj_cat={"mug": "mug", "lid": "lid"})
    step(s, "navigate to the left drawer of the kitchen counter")
    assert step(s, "pick up the mug")[0] is False
    step(s, "navigate to the cabinet 7")
    assert step(s, "open the cabinet 7")[0] is True
    assert step(s, "pick up the mug")[0] is True  # the marker is next to its drawer
    s2 = _state(obj_loc={"lid": FRIDGE_IN}, obj_cat={"lid": "lid"})
    step(s2, "navigate to the refrigerator")
    assert step(s2, "pick up the lid")[0] is True  # PDDL only checks cab_type receptacles
    s3 = _state(obj_loc={"lid": FRIDGE_IN}, obj_cat={"lid": "lid"})
    step(s3, "navigate to the refrigerator")
    assert step(s3, "pick up the lid", SimOptions(fridge_blocks_pick=True))[0] is False


def test_episodes_are_deterministic_and_distinct():
    a = generate_episode("base", 3, DATA)
    b = generate_episode("base", 3, DATA)
    assert a.instruction == b.instruction and a.state == b.state
    assert generate_episode("base", 4, DATA).instruction != a.instruction
    assert generate_episode("base", 3, DATA, base_seed=1).state != a.state


@pytest.mark.parametrize("split", SPLITS)
def test_every_split_episode_is_solvable_and_unsolved_at_start(split):
    options = SimOptions()
    for index in range(50):
        ep = generate_episode(split, index, DATA)
        assert not evaluate(ep.goal, ep.state, DATA), ep.episode_id
        plan = expert_plan(ep.state, ep.goal, DATA, options)
        state = ep.state.copy()
        for action_id in plan:
            assert apply_action(state, DATA, DATA.actions[action_id], options)[0]
        assert evaluate(ep.goal, state, DATA), (ep.episode_id, ep.instruction)
        assert len(plan) <= 20


def test_env_episode_control_and_info():
    env = gymnasium.make("EB-Habitat-v0").unwrapped
    obs, info = env.reset(seed=0, options={"episode_id": "base/0"})
    assert info["episode_id"] == "base/0" and info["split"] == "base" and len(info["actions"]) == 70
    assert "start position" in obs["text"]
    total = 0.0
    for action_id in env.expert_plan():
        obs, reward, terminated, truncated, info = env.step(action_id)
        total += reward
    assert terminated and not truncated and info["task_success"] and info["task_progress"] == 1.0
    assert total == pytest.approx(5.0)
    env.reset(options={"episode_id": "base/0"})
    for _ in range(10):
        _, _, terminated, truncated, info = env.step(ID["pick up the mug"])
    assert truncated and info["num_invalid_actions"] == 10 and not info["task_success"]
    env.reset(options={"episode_id": "base/0"})
    for _ in range(30):
        _, _, terminated, truncated, info = env.step(ID["navigate to the sofa"])
    assert truncated and info["num_steps"] == 30


def test_env_rejects_bad_input():
    env = gymnasium.make("EB-Habitat-v0").unwrapped
    with pytest.raises(ValueError, match="episode id"):
        env.reset(options={"episode_id": "nosuch/1"})
    env.reset(options={"episode_id": "base/1"})
    with pytest.raises(ValueError):
        env.step(70)


def test_task_progress_is_sticky_fraction_of_subgoals():
    env = gymnasium.make("EB-Habitat-v0").unwrapped
    env.reset(options={"episode_id": "base/0"})
    plan = env.expert_plan()
    _, _, _, _, info = env.step(plan[0])
    assert 0 < info["task_progress"] < 1
    first = info["task_progress"]
    _, _, _, _, info = env.step(ID["navigate to the cabinet 4"])
    assert info["task_progress"] == first
