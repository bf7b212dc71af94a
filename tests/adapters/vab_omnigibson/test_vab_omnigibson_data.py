"""VAB-OmniGibson package data: the task list and goal texts against the source files, and the
hand-authored goal formalisation against the goal texts and the scenes."""

from __future__ import annotations

import ast
import json
import re

import pytest

from agent_runtime.adapters.vab_omnigibson.data import load_data
from agent_runtime.adapters.vab_omnigibson.goals import goal_for, parse_literal, potential
from agent_runtime.adapters.vab_omnigibson.scene import ACTIVITIES, KINDS, build_scene, parse_layout
from tests.conftest import REPO

DATA = load_data()


def _scene(activity: str, seed: int = 0):
    task = next(t for t in DATA.tasks if t.activity == activity)
    return build_scene(activity, task.scene, DATA.scene_rooms(task.scene), seed, task.index)


def test_tasks_and_goals_match_the_source(shared_data):
    src = shared_data / "vab_omnigibson"
    tasks = ast.literal_eval((src / "tasks.txt").read_text())
    goals = json.loads((src / "task_goal.json").read_text())
    assert len(tasks) == 181 and len(goals) == 45
    assert [(t.activity, t.scene) for t in DATA.tasks] == list(tasks)
    assert [t.episode_id for t in DATA.tasks] == [f"test/{i}" for i in range(181)]
    assert {a: DATA.goal_text(a) for a in DATA.activities} == goals


def test_every_activity_has_a_scene_and_a_goal():
    assert set(DATA.activities) == set(ACTIVITIES) == set(DATA.goal_spec["activities"])
    for task in DATA.tasks:
        assert task.scene in DATA.raw["scene_rooms"]


def test_every_cite_is_verbatim_goal_text(shared_data):
    goals = json.loads((shared_data / "vab_omnigibson" / "task_goal.json").read_text())
    for activity, entry in DATA.goal_spec["activities"].items():
        assert "notes" in entry, activity
        for option in entry["options"]:
            for group in option:
                cites = [group["cites"]] if isinstance(group["cites"], str) else group["cites"]
                assert cites, activity
                for cite in cites:
                    assert cite in goals[activity], (activity, cite)


@pytest.mark.parametrize("activity", sorted(ACTIVITIES))
def test_goal_ids_exist_in_the_scene(activity):
    scene = _scene(activity)
    names = {o.name for o in scene.objs.values()}
    # every `k.category` the goal text mentions is that object in the scene
    for oid, cat in re.findall(r"\b(\d+)\.([a-z_-]+)", DATA.goal_text(activity)):
        assert f"{oid}.{cat}" in names, (activity, oid, cat)
    # and every literal names scene objects by their real ids
    for lit in goal_for(activity).literals():
        for oid, name in zip(lit.args, lit.names, strict=True):
            assert scene.objs[oid].name == name, (activity, name)


@pytest.mark.parametrize("activity", sorted(ACTIVITIES))
def test_floors_are_task_objects_only_when_the_goal_uses_a_floor(activity):
    # OGS/env.py keeps floor objects only when a goal condition mentions a floor.
    scene = _scene(activity)
    floors = [o for o in scene.objs.values() if o.category == "floor"]
    uses = any(
        scene.objs[a].category == "floor" for lit in goal_for(activity).literals() for a in lit.args
    )
    assert bool(floors) == uses


def test_layouts_use_known_categories_and_consecutive_ids():
    for activity, spec in ACTIVITIES.items():
        ids = []
        for row_ids, cat, _, _ in parse_layout(spec.layout):
            assert cat in KINDS, (activity, cat)
            ids += row_ids
        assert sorted(ids) == list(range(1, len(ids) + 1)), activity


def test_no_task_starts_solved():
    for task in DATA.tasks:
        scene = build_scene(task.activity, task.scene, DATA.scene_rooms(task.scene), 0, task.index)
        assert potential(goal_for(task.activity), scene.objs) < 1.0, task


def test_initial_potential_counts_goal_facts_true_at_the_start():
    # the closed fridge and the groceries already in the sack
    assert potential(goal_for("freeze_fruit"), _scene("freeze_fruit").objs) == pytest.approx(1 / 9)
    assert potential(
        goal_for("delivering_groceries_to_doorstep"),
        _scene("delivering_groceries_to_doorstep").objs,
    ) == pytest.approx(3 / 5)


def test_scenes_are_deterministic_per_task_and_seed():
    a, b = _scene("store_beer", 3), _scene("store_beer", 3)
    assert a.spots == b.spots and a.start_yaw == b.start_yaw
    bearings = {
        tuple(sorted((k, v.bearing) for k, v in _scene("store_beer", s).spots.items()))
        for s in range(8)
    }
    assert len(bearings) > 1


def test_rooms_come_from_the_scene_and_missing_types_are_added():
    scene = _scene("store_beer")  # Beechwood_0_int
    assert scene.rooms[:3] == ["private_office_0", "living_room_0", "kitchen_0"]
    assert scene.start_room == "kitchen_0" and scene.added_rooms == []
    for task in DATA.tasks:
        s = build_scene(task.activity, task.scene, DATA.scene_rooms(task.scene), 0, task.index)
        assert all(r in s.rooms for r in s.room_of_type.values())
        assert len(set(s.rooms)) == len(s.rooms)


def test_literal_parser():
    lit = parse_literal("not open(9.refrigerator)")
    assert (lit.pred, lit.args, lit.negated) == ("open", (9,), True)
    assert str(parse_literal("inside(5.candle, 1.basket)")) == "inside(5.candle, 1.basket)"
    with pytest.raises(ValueError):
        parse_literal("inside(5.candle)")
    with pytest.raises(ValueError):
        parse_literal("levitating(5.candle)")


def test_readme_documents_every_activity():
    readme = (REPO / "adapters" / "vab_omnigibson" / "README.md").read_text()
    for activity in ACTIVITIES:
        assert f"| `{activity}` |" in readme, activity
