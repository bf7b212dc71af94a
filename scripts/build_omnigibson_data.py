"""Build `adapters/vab_omnigibson/data/omnigibson.json` from the VAB-OmniGibson task files in ../shared/data.

    python scripts/build_omnigibson_data.py [--shared ../shared/data] [--check]

Inputs (VisualAgentBench `src/server/tasks/omnigibson/vab_omnigibson_src/task/`): `tasks.txt`
(the 181 (activity, scene) test tuples, a Python literal) and `task_goal.json` (the 45 English
goals). The room lists per scene are a table in this file (see SCENE_ROOMS). `--check` exits
non-zero when the committed file differs from a fresh build.
"""

from __future__ import annotations

import ast
import json
import sys
from pathlib import Path
from typing import Any

from datafile import build_args, render, write_or_check

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "adapters" / "vab_omnigibson" / "data" / "omnigibson.json"

# Room instance names per scene, in the order of BEHAVIOR's
# `bddl/generated_data/combined_room_object_list.json` (StanfordVL/bddl), which lists the room
# instances of each iGibson/OmniGibson scene. The harness prints `scene._seg_map.
# room_ins_id_to_ins_name` (OGS/env.py); VAB's own scene files are not public, so this public
# list stands in for it. The three scenes that list does not cover are inferred (marked).
# fmt: off
SCENE_ROOMS: dict[str, list[str]] = {
    "Beechwood_0_int": [
        "private_office_0", "living_room_0", "kitchen_0", "utility_room_0", "living_room_1",
        "bathroom_0", "dining_room_0", "corridor_0", "storage_room_2", "storage_room_0",
        "storage_room_1",
    ],
    "Beechwood_1_int": [
        "bedroom_0", "childs_room_1", "childs_room_0", "bathroom_1", "television_room_0",
        "closet_0", "bathroom_0", "playroom_0", "corridor_0", "storage_room_0", "closet_1",
        "closet_2", "storage_room_1", "storage_room_2",
    ],
    "Benevolence_0_int": ["bathroom_0", "corridor_0", "empty_room_0", "entryway_0"],
    "Benevolence_1_int": [
        "kitchen_0", "living_room_0", "dining_room_0", "corridor_0", "storage_room_0",
        "pantry_room_0",
    ],
    "Benevolence_2_int": [
        "bathroom_1", "bedroom_0", "bedroom_1", "corridor_0", "bathroom_0", "closet_0", "closet_1",
    ],
    "Ihlen_0_int": [
        "dining_room_0", "living_room_0", "storage_room_1", "storage_room_0", "corridor_0",
        "bathroom_0", "garage_0",
    ],
    "Ihlen_1_int": [
        "bathroom_0", "bedroom_1", "bedroom_0", "bedroom_2", "kitchen_0", "corridor_0",
        "dining_room_0", "living_room_0", "storage_room_0", "corridor_1", "staircase_0",
        "storage_room_2", "storage_room_1",
    ],
    "Merom_0_int": [
        "playroom_0", "utility_room_0", "bathroom_0", "childs_room_0", "living_room_0",
        "storage_room_0", "closet_0",
    ],
    "Merom_1_int": [
        "bathroom_0", "kitchen_0", "childs_room_0", "living_room_0", "empty_room_0", "bedroom_0",
        "corridor_0", "closet_0", "staircase_0", "dining_room_0", "closet_1", "empty_room_1",
    ],
    "Pomaria_0_garden": [
        "garden_0", "bathroom_0", "bedroom_1", "bedroom_0", "private_office_0", "corridor_0",
        "television_room_0", "closet_0", "storage_room_0", "closet_1",
    ],
    "Pomaria_0_int": [
        "bathroom_0", "bedroom_1", "bedroom_0", "private_office_0", "corridor_0",
        "television_room_0", "storage_room_0", "closet_0", "closet_1",
    ],
    "Pomaria_1_int": [
        "utility_room_0", "kitchen_0", "pantry_room_0", "corridor_0", "bathroom_0",
        "living_room_0", "storage_room_0",
    ],
    "Pomaria_2_int": [
        "bathroom_0", "bedroom_0", "corridor_0", "bathroom_1", "storage_room_0", "closet_0",
        "closet_1",
    ],
    "Rs_int": ["bedroom_0", "kitchen_0", "entryway_0", "living_room_0", "bathroom_0"],
    "Wainscott_0_int": [
        "bedroom_0", "kitchen_0", "living_room_2", "dining_room_0", "living_room_0",
        "living_room_1", "corridor_0", "storage_room_1", "storage_room_0", "bathroom_1",
        "storage_room_2", "bathroom_0",
    ],
    "Wainscott_1_int": [
        "bathroom_0", "bedroom_2", "bedroom_1", "bedroom_0", "utility_room_0", "playroom_0",
        "private_office_0", "corridor_0", "exercise_room_0", "bathroom_1", "storage_room_0",
        "closet_1", "storage_room_1", "storage_room_2", "storage_room_3", "closet_0",
    ],
    # Inferred: not in that list. The BEHAVIOR-1K challenge task notes name kitchen_0,
    # living_room_0, garden_0 and garage_0 for house_double_floor_lower; bathroom_0 and
    # corridor_0 are added because VAB runs laying_tile_floors and opening_doors there.
    "house_double_floor_lower": [
        "bathroom_0", "corridor_0", "garage_0", "garden_0", "kitchen_0", "living_room_0",
    ],
    "house_double_floor_upper": ["bathroom_0", "bedroom_0", "bedroom_1", "corridor_0"],
    "grocery_store_cafe": ["grocery_store_0"],
}
# fmt: on
INFERRED_SCENES = ["house_double_floor_lower", "house_double_floor_upper", "grocery_store_cafe"]


def build(shared: Path) -> dict[str, Any]:
    src = shared / "vab_omnigibson"
    tasks = ast.literal_eval((src / "tasks.txt").read_text(encoding="utf-8"))
    goals = json.loads((src / "task_goal.json").read_text(encoding="utf-8"))
    missing = sorted({s for _, s in tasks} - set(SCENE_ROOMS))
    if missing:
        raise SystemExit(f"no room list for scenes: {', '.join(missing)}")
    unknown = sorted({a for a, _ in tasks} - set(goals))
    if unknown:
        raise SystemExit(f"no goal text for activities: {', '.join(unknown)}")
    return {
        "_source": "built by scripts/build_omnigibson_data.py from ../shared/data/vab_omnigibson",
        "tasks": [[a, s] for a, s in tasks],
        "goals": goals,
        "scene_rooms": {s: SCENE_ROOMS[s] for s in sorted({s for _, s in tasks})},
        "inferred_scenes": INFERRED_SCENES,
    }


def main() -> int:
    args = build_args(__doc__)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    return write_or_check(OUT, render(build(args.shared)), args.check)


if __name__ == "__main__":
    sys.exit(main())
