"""Build `adapters/eb_habitat/data/habitat.json` from the EB-Habitat configs in ../shared/data.

    python scripts/build_habitat_data.py [--shared ../shared/data] [--check]

Inputs (EmbodiedBench `envs/eb_habitat/`): `config/pddl_domain_replica_cad.yaml` (constants,
actions), `config/dataset.yaml` (categories, receptacles, markers, receptacle limits) and
`config/instructions.yaml` (LLaRP instruction templates, goals, samplers, name mappings).
`--check` exits non-zero when the committed file differs from a fresh build.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import yaml
from datafile import build_args, render, write_or_check

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "adapters" / "eb_habitat" / "data" / "habitat.json"

# Natural-language names of nav/place entities, as EBHabEnv's
# `transform_action_to_natural_language` + `add_receptacle` produce them (ENV_REFERENCE §3.1).
ENTITY_TEXT = {
    "cab_push_point_7": "cabinet 7",
    "cab_push_point_6": "cabinet 6",
    "cab_push_point_5": "cabinet 5",
    "cab_push_point_4": "cabinet 4",
    "fridge_push_point": "refrigerator push point",
    "receptacle_aabb_Chr1_Top1_frl_apartment_chair_01": "chair 1",
    "receptacle_aabb_Tbl1_Top1_frl_apartment_table_01": "table 1",
    "receptacle_aabb_Tbl2_Top1_frl_apartment_table_02": "table 2",
    "receptacle_aabb_TvStnd1_Top1_frl_apartment_tvstand": "TV stand",
    "receptacle_aabb_sink_kitchen_counter": "sink in the kitchen",
    "receptacle_aabb_counter_right_kitchen_counter": "right counter in the kitchen",
    "receptacle_aabb_counter_left_kitchen_counter": "left counter in the kitchen",
    "receptacle_aabb_Sofa_frl_apartment_sofa": "sofa",
    "receptacle_aabb_middle_topfrl_apartment_refrigerator": "refrigerator",
    "receptacle_aabb_drawer_left_top_frl_apartment_kitchen_counter": "left drawer of the kitchen counter",
    "receptacle_aabb_drawer_right_top_frl_apartment_kitchen_counter": "right drawer of the kitchen counter",
}

# Symbolic co-location (our inference, documented in adapters/eb_habitat/README.md): the drawer
# receptacles sit behind the cabinet markers with the same friendly name (dataset.yaml markers +
# instructions.yaml name_mappings: cab_push_point_7 = left drawer, cab_push_point_5 = right
# drawer), and the fridge interior is at the fridge push point.
NEAR_GROUPS = [
    ["receptacle_aabb_middle_topfrl_apartment_refrigerator", "fridge_push_point"],
    ["receptacle_aabb_drawer_left_top_frl_apartment_kitchen_counter", "cab_push_point_7"],
    ["receptacle_aabb_drawer_right_top_frl_apartment_kitchen_counter", "cab_push_point_5"],
]
CONTAINERS = {
    "receptacle_aabb_middle_topfrl_apartment_refrigerator": "fridge_push_point",
    "receptacle_aabb_drawer_left_top_frl_apartment_kitchen_counter": "cab_push_point_7",
    "receptacle_aabb_drawer_right_top_frl_apartment_kitchen_counter": "cab_push_point_5",
}

# Spatial referring expressions for the spatial_relationship split. The real EB-Habitat
# spatial instructions live in LFS pickles that are not public, and instructions.yaml strips
# 93b2ef41's semantics, so these are authored here from the receptacle names.
SPATIAL_REFS = {
    "receptacle_aabb_counter_left_kitchen_counter": ["the counter to the left of the sink"],
    "receptacle_aabb_counter_right_kitchen_counter": ["the counter to the right of the sink"],
    "receptacle_aabb_sink_kitchen_counter": ["the basin between the two kitchen counters"],
    "receptacle_aabb_TvStnd1_Top1_frl_apartment_tvstand": ["the stand under the television"],
    "receptacle_aabb_Tbl1_Top1_frl_apartment_table_01": ["the darker of the two tables"],
    "receptacle_aabb_Tbl2_Top1_frl_apartment_table_02": ["the lighter of the two tables"],
    "receptacle_aabb_Sofa_frl_apartment_sofa": ["the long seat facing the TV stand"],
}
SPATIAL_TEMPLATES = [
    "Move a `target_object_name` from the `source_receptacle_name` to `spatial_ref`.",
    "Find a `target_object_name` and put it on `spatial_ref`.",
    "Bring the `target_object_name` that is on the `source_receptacle_name` to `spatial_ref`.",
]

# Which LLaRP instruction families make up each EB split (our reconstruction; see README).
SPLITS: dict[str, list[dict[str, Any]]] = {
    "base": [
        {"instruct_id": "42f1b012", "lang": "eval", "types": "eval"},
        {"instruct_id": "f0917e29", "lang": "eval", "types": "eval"},
        {"instruct_id": "fd8dd56c", "lang": "eval", "types": "eval"},
        {"instruct_id": "6e7f4383", "lang": "eval", "types": "eval"},
        {"instruct_id": "9a1dd6ee", "lang": "eval", "types": "eval"},
        {"instruct_id": "6e3da8a1", "lang": "eval", "types": "eval"},
        {"instruct_id": "68216d8c", "lang": "eval", "types": "eval"},
    ],
    "common_sense": [
        {"instruct_id": "21e2ce5f", "lang": "semantics", "types": "train"},
        {"instruct_id": "f0917e29", "lang": "semantics", "types": "train"},
        {"instruct_id": "68216d8c", "lang": "eval", "types": "eval"},
    ],
    "complex_instruction": [
        {"instruct_id": "f0917e29", "lang": "distraction", "types": "eval"},
        {"instruct_id": "5d5460d6", "lang": "train", "types": "eval"},
        {"instruct_id": "e75d9d69", "lang": "train", "types": "eval"},
    ],
    "spatial_relationship": [
        {"instruct_id": "93b2ef41", "lang": "spatial", "types": "train"},
    ],
    "visual_appearance": [
        {"instruct_id": "8a66dec9", "lang": "semantics", "types": "train"},
    ],
    "long_horizon": [
        {"instruct_id": "db3119cd", "lang": "train", "types": "train"},
        {
            "instruct_id": "fd8dd56c",
            "lang": "train",
            "types": "train",
            "hidden": ["source_recep_2"],
        },
        {
            "instruct_id": "3ef02c70",
            "lang": "train",
            "types": "train",
            "instances": {"object_name": {"count": [2, 3], "recep": None}},
        },
        {
            "instruct_id": "92bcf9b3",
            "lang": "train",
            "types": "train",
            "instances": {"object_name": {"count": [2, 3], "recep": "receptacle1"}},
        },
    ],
}


def _load(path: Path) -> Any:
    with path.open(encoding="utf-8") as fh:
        return yaml.safe_load(fh)


def _actions(
    domain: dict[str, Any], receptacles: list[str], cats: list[str]
) -> list[dict[str, str]]:
    """The 70 actions in domain order, entities in constant order (ENV_REFERENCE §3.1)."""
    constants = [c["name"] for c in domain["constants"]]
    cabs = [c["name"] for c in domain["constants"] if c["expr_type"] == "cab_type"]
    fridge = [c["name"] for c in domain["constants"] if c["expr_type"] == "fridge_type"]
    nav_targets = [c for c in constants if c in cabs or c in fridge] + receptacles
    allowed = ("nav", "pick", "place", "open_fridge", "close_fridge", "open_cab", "close_cab")
    out: list[dict[str, str]] = []
    for action in domain["actions"]:
        name = action["name"]
        if not name.startswith(allowed):
            continue
        if name == "nav":
            out += [
                {"pddl": f"nav({e})", "name": f"navigate to the {ENTITY_TEXT[e]}"}
                for e in nav_targets
            ]
        elif name == "pick":
            out += [{"pddl": f"pick_{c}(robot_0)", "name": f"pick up the {c}"} for c in cats]
        elif name == "place":
            out += [
                {"pddl": f"place({r})", "name": f"place at the {ENTITY_TEXT[r]}"}
                for r in receptacles
            ]
        elif name in ("open_fridge", "close_fridge"):
            verb = name.split("_")[0]
            out += [{"pddl": f"{name}({f})", "name": f"{verb} the refrigerator"} for f in fridge]
        else:
            verb = name.split("_")[0]
            out += [{"pddl": f"{name}({c})", "name": f"{verb} the {ENTITY_TEXT[c]}"} for c in cabs]
    return out


def build(shared: Path) -> dict[str, Any]:
    cfg = shared / "eb_habitat" / "config"
    domain = _load(cfg / "pddl_domain_replica_cad.yaml")
    dataset = _load(cfg / "dataset.yaml")
    instructions = _load(cfg / "instructions.yaml")
    groups = {k: v["included"] for k, v in dataset["category_groups"].items()}
    recep_sets = {
        r["name"]: r["included_receptacle_substrings"] for r in dataset["receptacle_sets"]
    }
    receptacles = recep_sets["all_receps"]
    cats = groups["all_cats"]
    instr: dict[str, Any] = {}
    for key, spec in instructions["instructions"].items():
        semantics = []
        for sem_id, sem in (spec.get("semantics") or {}).items():
            lang = ((sem.get("lang") or {}).get("train")) or []
            match = {k: v for k, v in (sem.get("match_objs") or {}).items() if v}
            if lang and match:
                semantics.append({"id": sem_id, "match_objs": match, "lang": lang})
        instr[key] = {
            "lang": {k: v for k, v in (spec.get("lang") or {}).items() if v},
            "tags": spec.get("tags", []),
            "solution_template": spec.get("solution_template", []),
            "goal_expr": spec["goal_expr"],
            "sampled_receps": spec.get("sampled_receps") or {},
            "sampled_objects": spec.get("sampled_objects") or {},
            "start_preds": spec.get("start_preds") or [],
            "semantics": semantics,
        }
    return {
        "_source": "built by scripts/build_habitat_data.py from ../shared/data/eb_habitat/config",
        "categories": cats,
        "category_groups": groups,
        "receptacles": receptacles,
        "receptacle_sets": recep_sets,
        "max_objects_per_receptacle": dict(dataset["max_objects_per_receptacle"]),
        "clutter_per_episode": dataset["object_samplers"][0]["params"]["num_samples"][0],
        "cabinets": [c["name"] for c in domain["constants"] if c["expr_type"] == "cab_type"],
        "fridge": [c["name"] for c in domain["constants"] if c["expr_type"] == "fridge_type"][0],
        "entity_text": ENTITY_TEXT,
        "near_groups": NEAR_GROUPS,
        "containers": CONTAINERS,
        "name_mappings": instructions["name_mappings"],
        "actions": _actions(domain, receptacles, cats),
        "instructions": instr,
        "spatial_refs": SPATIAL_REFS,
        "spatial_templates": SPATIAL_TEMPLATES,
        "splits": SPLITS,
    }


def main() -> int:
    args = build_args(__doc__)
    return write_or_check(OUT, render(build(args.shared)), args.check)


if __name__ == "__main__":
    sys.exit(main())
