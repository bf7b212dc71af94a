"""Each taxonomy rule on the feedback strings and state the symbolic simulator really produces."""

from __future__ import annotations

import pytest

from agent_runtime.adapters.eb_habitat.data import load_data
from agent_runtime.adapters.eb_habitat.sim import (
    HabState,
    SimOptions,
    apply_action,
    failure_context,
)
from agent_runtime.taxonomy import failure_taxonomy, load_rules

DATA = load_data()
ID = {a.name: a.action_id for a in DATA.actions}
SOFA = "receptacle_aabb_Sofa_frl_apartment_sofa"
LEFT_DRAWER = "receptacle_aabb_drawer_left_top_frl_apartment_kitchen_counter"
RULES = load_rules("eb_habitat")


def scene(**kw) -> HabState:
    s = HabState(
        obj_loc={"apple": SOFA, "mug": LEFT_DRAWER},
        obj_cat={"apple": "apple", "mug": "mug"},
        cab_open={c: False for c in DATA.cabinets},
    )
    for k, v in kw.items():
        setattr(s, k, v)
    return s


def fail(state: HabState, actions: list[str]) -> tuple[str, str, dict, str | None]:
    """Run `actions`; the last must fail. Returns what the classifier sees."""
    previous = None
    for name in actions[:-1]:
        ok, _ = apply_action(state, DATA, DATA.actions[ID[name]], SimOptions())
        assert ok, name
        previous = name
    action = DATA.actions[ID[actions[-1]]]
    ctx = failure_context(state, DATA, action, SimOptions())
    ok, feedback = apply_action(state, DATA, action, SimOptions())
    assert not ok
    return actions[-1], feedback, ctx, previous


CASES = [
    ("pick-while-holding", ["navigate to the sofa", "pick up the apple", "pick up the apple"]),
    ("pick-absent-object", ["navigate to the sofa", "pick up the lego"]),
    (
        "pick-from-closed-container",
        ["navigate to the left drawer of the kitchen counter", "pick up the mug"],
    ),
    ("pick-without-navigation", ["pick up the apple"]),
    ("pick-at-wrong-place", ["navigate to the table 1", "pick up the apple"]),
    ("place-empty-hand", ["place at the sofa"]),
    (
        "place-without-navigation",
        ["navigate to the sofa", "pick up the apple", "place at the table 1"],
    ),
    (
        "place-at-wrong-place",
        [
            "navigate to the sofa",
            "pick up the apple",
            "navigate to the table 2",
            "place at the table 1",
        ],
    ),
    (
        "open-already-open",
        [
            "navigate to the refrigerator push point",
            "open the refrigerator",
            "open the refrigerator",
        ],
    ),
    ("close-already-closed", ["navigate to the refrigerator push point", "close the refrigerator"]),
    ("open-close-without-navigation", ["open the cabinet 7"]),
    ("open-close-at-wrong-place", ["navigate to the sofa", "open the cabinet 7"]),
]


@pytest.mark.parametrize(("rule_id", "actions"), CASES, ids=[c[0] for c in CASES])
def test_rule_on_real_feedback(rule_id, actions):
    action, feedback, ctx, previous = fail(scene(), actions)
    rule = RULES.classify(action, feedback, ctx, previous)
    assert rule is not None and rule.id == rule_id, (feedback, ctx, previous)


def test_every_rule_has_a_case():
    assert {r.id for r in RULES.rules} == {c[0] for c in CASES}


def test_without_simulator_context_rules_fall_back_on_feedback_and_history():
    # The real EBHabEnv gives no failure_context: context rules are skipped, not guessed.
    action, feedback, _, previous = fail(scene(), ["navigate to the sofa", "pick up the lego"])
    assert RULES.classify(action, feedback, {}, previous).id == "pick-at-wrong-place"


def test_failure_taxonomy_counts_steps_in_order():
    steps = [
        {
            "episode_id": "e",
            "env_step": 0,
            "action_name": "navigate to the sofa",
            "success": True,
            "feedback": "ok",
        },
        {
            "episode_id": "e",
            "env_step": 1,
            "action_name": "place at the sofa",
            "success": False,
            "feedback": "Last action is invalid. Robot cannot place any object when not holding something. Please pick the object before place it.",
        },
        {"episode_id": "e", "env_step": None, "status": "invalid_output"},
        {
            "episode_id": "f",
            "env_step": 0,
            "action_name": "pick up the apple",
            "success": False,
            "feedback": "Last action is invalid. Robot cannot pick any object that is not near the robot. Navigate to other place to find the object.",
        },
        {"episode_id": "f", "env_step": None, "status": "empty_plan"},
    ]
    t = failure_taxonomy(steps, RULES)
    assert t["total_failures"] == 2 and t["planning_errors"] == 2
    assert (
        t["subtypes"]["wrong_action_sequence"] == 1 and t["subtypes"]["missing_prerequisite"] == 1
    )
    assert t["subtypes"]["termination"] == 1
    assert t["rules"] == {"pick-without-navigation": 1, "place-empty-hand": 1}


# -- EB-ALFRED ------------------------------------------------------------------------------------
ALFRED_RULES = load_rules("eb_alfred")

ALFRED_CASES = [
    ("find-absent-object", ["find a Bread"]),
    ("pick-absent-object", ["pick up the Bread"]),
    ("pick-while-holding", ["find a Apple", "pick up the Apple", "pick up the Knife"]),
    ("pick-from-closed-container", ["find a Apple", "pick up the Mug"]),
    ("pick-without-find", ["pick up the Egg"]),
    ("pick-after-wrong-find", ["find a Fridge", "pick up the Egg"]),
    ("put-empty-hand", ["put down the object in hand"]),
    (
        "put-on-non-receptacle",
        ["find a Apple", "pick up the Apple", "find a Knife", "put down the object in hand"],
    ),
    (
        "put-into-closed",
        ["find a Apple", "pick up the Apple", "find a Fridge", "put down the object in hand"],
    ),
    ("open-close-absent", ["open the Safe"]),
    ("open-close-same-state", ["find a Fridge", "close the Fridge"]),
    ("open-close-from-afar", ["open the Fridge"]),
    ("open-close-failed", ["find a Apple", "open the Fridge"]),
    ("toggle-absent", ["turn on the DeskLamp"]),
    ("toggle-same-state", ["find a Faucet", "turn on the Faucet", "turn on the Faucet"]),
    ("toggle-failed", ["turn on the Faucet"]),
    ("slice-absent", ["slice the Bread"]),
    ("slice-without-knife", ["find a Apple", "slice the Apple"]),
    ("slice-failed", ["find a Knife", "pick up the Knife", "find a Fridge", "slice the Apple"]),
]


@pytest.mark.parametrize(("rule_id", "actions"), ALFRED_CASES, ids=[c[0] for c in ALFRED_CASES])
def test_alfred_rule_on_real_feedback(rule_id, actions):
    from agent_runtime.adapters.eb_alfred.env import AlfredEnv, env_feedback
    from tests.adapters.eb_alfred.test_alfred import mini

    env = AlfredEnv()
    env.sim = mini()
    previous = None
    for name in actions[:-1]:
        assert env.sim.step(name) == "", name
        previous = name
    context = env._failure_context(actions[-1])
    message = env.sim.step(actions[-1])
    assert message, "the last action must fail"
    rule = ALFRED_RULES.classify(actions[-1], env_feedback(message, env.sim), context, previous)
    assert rule is not None and rule.id == rule_id, (message, context, previous)


def test_alfred_rules_for_harness_strings_the_sim_does_not_produce():
    put = "Last action is invalid. Putting the object on Fridge failed. First check the receptacle is open or not. Also try other instances of the receptacle"
    assert (
        ALFRED_RULES.classify("put down the object in hand", put, {}, "open the Fridge").id
        == "put-rejected"
    )
    moved = "Last action is invalid. Cannot move to Fridge"
    assert ALFRED_RULES.classify("find a Fridge", moved, {}, None).id == "find-unreachable"


def test_every_alfred_rule_has_a_case():
    covered = {c[0] for c in ALFRED_CASES} | {"put-rejected", "find-unreachable"}
    assert {r.id for r in ALFRED_RULES.rules} == covered


def test_a_family_without_rules_counts_its_failures_as_unclassified():
    rules = load_rules("no_such_family")
    steps = [
        {"episode_id": "base/0", "env_step": 0, "success": False, "action_name": "pick up x",
         "feedback": "failed"},
    ]  # fmt: skip
    counts = failure_taxonomy(steps, rules)
    assert rules.rules == () and counts["subtypes"]["unclassified"] == 1
