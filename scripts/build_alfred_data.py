"""Build `adapters/eb_alfred/data/alfred.json` from the EB-ALFRED data in ../shared/data.

    python scripts/build_alfred_data.py [--shared ../shared/data] [--check]

Inputs: `eb_alfred/splits/*.json` (the six 50-episode eval splits), `eb_alfred/trajectories.jsonl`
(one record per (trial, repeat): scene poses and toggles, PDDL parameters, the high-level expert
plan), `eb_alfred/layouts/FloorPlanN-{objects,openable}.json` and
`eb_alfred/reference/alfred_constants.json`. Only what the symbolic simulator reads is kept.
`--check` exits non-zero when the committed file differs from a fresh build.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path
from typing import Any

from datafile import build_args, write_or_check

from agent_runtime.adapters.eb_alfred import SPLITS as ALFRED_SPLITS

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "adapters" / "eb_alfred" / "data" / "alfred.json"
SPLITS = ALFRED_SPLITS

# EmbodiedBench ALF/utils.py: alfred_objs, alfred_pick_obj, alfred_open_obj, alfred_toggle_obj,
# alfred_slice_obj, in the harness's order (ENV_REFERENCE §2.1). These lists define action ids.
ALFRED_OBJS = (
    "Cart, Potato, Faucet, Ottoman, CoffeeMachine, Candle, CD, Pan, Watch, HandTowel, SprayBottle, "
    "BaseballBat, CellPhone, Kettle, Mug, StoveBurner, Bowl, Toilet, DiningTable, Spoon, TissueBox, "
    "Shelf, Apple, TennisRacket, SoapBar, Cloth, Plunger, FloorLamp, ToiletPaperHanger, CoffeeTable, "
    "Spatula, Plate, Bed, Glassbottle, Knife, Tomato, ButterKnife, Dresser, Microwave, CounterTop, "
    "GarbageCan, WateringCan, Vase, ArmChair, Safe, KeyChain, Pot, Pen, Cabinet, Desk, Newspaper, "
    "Drawer, Sofa, Bread, Book, Lettuce, CreditCard, AlarmClock, ToiletPaper, SideTable, Fork, Box, "
    "Egg, DeskLamp, Ladle, WineBottle, Pencil, Laptop, RemoteControl, BasketBall, DishSponge, Cup, "
    "SaltShaker, PepperShaker, Pillow, Bathtub, SoapBottle, Statue, Fridge, Sink"
).split(", ")
ALFRED_PICK = (
    "KeyChain, Potato, Pot, Pen, Candle, CD, Pan, Watch, Newspaper, HandTowel, SprayBottle, "
    "BaseballBat, Bread, CellPhone, Book, Lettuce, CreditCard, Mug, AlarmClock, Kettle, ToiletPaper, "
    "Bowl, Fork, Box, Egg, Spoon, TissueBox, Apple, TennisRacket, Ladle, WineBottle, Cloth, Plunger, "
    "SoapBar, Pencil, Laptop, RemoteControl, BasketBall, DishSponge, Cup, Spatula, SaltShaker, Plate, "
    "PepperShaker, Pillow, Glassbottle, SoapBottle, Knife, Statue, Tomato, ButterKnife, WateringCan, Vase"
).split(", ")
ALFRED_OPEN = ["Safe", "Laptop", "Fridge", "Box", "Microwave", "Cabinet", "Drawer"]
ALFRED_TOGGLE = ["Microwave", "DeskLamp", "FloorLamp", "Faucet"]
ALFRED_SLICE = ["Potato", "Lettuce", "Tomato", "Apple", "Bread"]
CONSTANT_KEYS = (
    "VAL_RECEPTACLE_OBJECTS",
    "VAL_ACTION_OBJECTS",
    "OPENABLE_CLASS_LIST",
    "MOVABLE_RECEPTACLES",
    "RECEPTACLES",
    "VISIBILITY_DISTANCE",
    "OBJECTS_LOWER_TO_UPPER",
)
_ID = re.compile(r"^[A-Za-z]+\|[^|]+\|[^|]+\|[^|]+(\|[A-Za-z]+)?$")


def global_actions() -> list[str]:
    acts = [f"find a {o}" for o in ALFRED_OBJS] + [f"pick up the {o}" for o in ALFRED_PICK]
    acts += ["put down the object in hand", "drop the object in hand"]
    for o in ALFRED_OPEN:
        acts += [f"open the {o}", f"close the {o}"]
    for o in ALFRED_TOGGLE:
        acts += [f"turn on the {o}", f"turn off the {o}"]
    acts += [f"slice the {o}" for o in ALFRED_SLICE]
    assert len(acts) == 162
    return acts


def _ids_in(value: Any) -> set[str]:
    """THOR objectIds mentioned anywhere in a plan step."""
    found: set[str] = set()
    if isinstance(value, str) and _ID.match(value):
        found.add(value)
    elif isinstance(value, dict):
        for v in value.values():
            found |= _ids_in(v)
    elif isinstance(value, list):
        for v in value:
            found |= _ids_in(v)
    return found


def _trial(record: dict[str, Any]) -> dict[str, Any]:
    scene = record["scene"]
    steps = []
    for h in record["high_pddl"]:
        pa = h["planner_action"]
        step: dict[str, Any] = {"action": pa["action"], "args": h["discrete_action"]["args"]}
        for key in ("objectId", "receptacleObjectId"):
            if key in pa:
                step[key] = pa[key]
        for key in ("coordinateObjectId", "coordinateReceptacleObjectId"):
            if key in pa:
                kind, box = pa[key]
                step[key] = [kind, [round(v / 4, 3) for v in box]]  # grid units (0.25 m) -> m
        steps.append(step)
    ids = set()
    for part in (record["high_pddl"], record["low_actions"]):
        ids |= _ids_in(part)
    return {
        "task_type": record["task_type"],
        "pddl_params": record["pddl_params"],
        "floor_plan": scene["floor_plan"],
        "objects": [
            [
                p["objectName"].split("_")[0],
                round(p["position"]["x"], 4),
                round(p["position"]["y"], 4),
                round(p["position"]["z"], 4),
            ]
            for p in scene["object_poses"]
        ],
        "toggles": {t["objectType"]: t["isOn"] for t in scene["object_toggles"]},
        "dirty_and_empty": scene["dirty_and_empty"],
        "high_pddl": steps,
        "object_ids": sorted(ids),
    }


def build(shared: Path) -> dict[str, Any]:
    base = shared / "eb_alfred"
    records = [
        json.loads(line)
        for line in (base / "trajectories.jsonl").read_text().splitlines()
        if line.strip()
    ]
    trials = {}
    for r in records:
        trials.setdefault(r["task_id"], _trial(r))
    splits = {}
    for name in SPLITS:
        rows = json.loads((base / "splits" / f"{name}.json").read_text())
        splits[name] = [
            {
                "trial": r["task id"],
                "repeat_idx": r["repeat_idx"],
                "instruction": r["task description"],
                "task": r["full_scene_name"],
            }
            for r in rows
        ]
    plans = sorted({t["floor_plan"] for t in trials.values()})
    layouts = {
        fp: {
            "types": sorted(set(json.loads((base / "layouts" / f"{fp}-objects.json").read_text()))),
            "receptacles": sorted(
                json.loads((base / "layouts" / f"{fp}-openable.json").read_text())
            ),
        }
        for fp in plans
    }
    constants = json.loads((base / "reference" / "alfred_constants.json").read_text())
    return {
        "_source": "built by scripts/build_alfred_data.py from ../shared/data/eb_alfred",
        "global_actions": global_actions(),
        "objects": ALFRED_OBJS,
        "pick_objects": ALFRED_PICK,
        "open_objects": ALFRED_OPEN,
        "toggle_objects": ALFRED_TOGGLE,
        "slice_objects": ALFRED_SLICE,
        "constants": {k: constants[k] for k in CONSTANT_KEYS},
        "splits": splits,
        "trials": dict(sorted(trials.items())),
        "layouts": layouts,
    }


def render(data: dict[str, Any]) -> str:
    return json.dumps(data, separators=(",", ":"), ensure_ascii=False) + "\n"


def main() -> int:
    args = build_args(__doc__)
    return write_or_check(OUT, render(build(args.shared)), args.check)


if __name__ == "__main__":
    sys.exit(main())
