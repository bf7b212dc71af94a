"""Deterministic, seeded EB-Habitat episodes for each split, from the LLaRP instruction configs.

The real EB-Habitat episodes are LFS pickles that are not public. Each episode here is drawn
from the instruction families listed for its split in `habitat.json` (`splits`), with its own
RNG seeded from (base seed, split, index), so `base/7` is the same episode on every machine.
How they differ from the real ones is documented in adapters/eb_habitat/README.md.
"""

from __future__ import annotations

import hashlib
import random
from dataclasses import dataclass, field
from typing import Any

from agent_runtime.adapters.eb_habitat import SPLITS as SPLITS
from agent_runtime.adapters.eb_habitat.data import HabitatData
from agent_runtime.adapters.eb_habitat.goals import substitute
from agent_runtime.adapters.eb_habitat.sim import HabState
from agent_runtime.envs import parse_episode_id as split_episode_id

EPISODES_PER_SPLIT = 50


@dataclass
class HabEpisode:
    episode_id: str
    split: str
    index: int
    instruct_id: str
    instruction: str
    goal: dict[str, Any]
    state: HabState
    bindings: dict[str, str] = field(default_factory=dict)


def episode_rng(split: str, index: int, base_seed: int = 0) -> random.Random:
    digest = hashlib.sha256(f"eb-habitat:{base_seed}:{split}:{index}".encode()).digest()
    return random.Random(int.from_bytes(digest[:8], "big"))


def _pick_receptacles(
    spec: dict[str, Any], data: HabitatData, rng: random.Random
) -> dict[str, str]:
    chosen: dict[str, str] = {}
    for name, rule in spec["sampled_receps"].items():
        pool = list(data.raw["receptacle_sets"][rule.get("type", "open_air_receps")])
        pool = [
            r
            for r in pool
            if r not in {chosen[k] for k in rule.get("not_equal", []) if k in chosen}
        ]
        chosen[name] = rng.choice(pool)
    return chosen


def _category_pool(rule: dict[str, Any], types_key: str, data: HabitatData) -> list[str]:
    types = rule.get("types", {})
    group = types.get(types_key) or types.get("train") or "all_cats"
    return list(data.raw["category_groups"][group])


def _language(
    entry: dict[str, Any], spec: dict[str, Any], rng: random.Random, data: HabitatData
) -> tuple[str, dict[str, list[str]]]:
    """Pick a template; semantic families also fix the object categories they describe."""
    lang = entry["lang"]
    if lang == "semantics":
        sem = rng.choice(spec["semantics"])
        return rng.choice(sem["lang"]), dict(sem["match_objs"])
    if lang == "spatial":
        return rng.choice(data.raw["spatial_templates"]), {}
    return rng.choice(spec["lang"][lang]), {}


def generate_episode(split: str, index: int, data: HabitatData, base_seed: int = 0) -> HabEpisode:
    entries = data.raw["splits"][split]
    rng = episode_rng(split, index, base_seed)
    entry = entries[index % len(entries)]
    spec = data.raw["instructions"][entry["instruct_id"]]
    template, fixed_objs = _language(entry, spec, rng, data)

    receps = _pick_receptacles(spec, data, rng)
    hidden = entry.get("hidden", [])
    for name in hidden:
        if name in receps and rng.random() < 0.5:
            receps[name] = rng.choice(sorted(data.containers))

    state = HabState(cab_open={c: False for c in data.cabinets})
    for pred in spec["start_preds"]:
        if pred.startswith("opened_fridge"):
            state.fridge_open = True

    objects: dict[str, str] = {}
    counts: dict[str, int] = {}

    def add_instance(cat: str, where: str) -> None:
        counts[cat] = counts.get(cat, 0) + 1
        inst = cat if counts[cat] == 1 else f"{cat}_{counts[cat]}"
        state.obj_cat[inst] = cat
        state.obj_loc[inst] = where

    instances_rules = entry.get("instances", {})
    for name, rule in spec["sampled_objects"].items():
        pool = fixed_objs.get(name) or _category_pool(rule, entry["types"], data)
        taken = {objects[k] for k in rule.get("not_equal", []) if k in objects}
        pool = [c for c in pool if c not in taken] or pool
        cat = rng.choice(pool)
        objects[name] = cat
        inst_rule = instances_rules.get(name)
        if inst_rule:
            count = rng.randint(*inst_rule["count"])
            avoid = {receps.get(k) for k in ("targ_recep", "receptacle2")}
            for _ in range(count):
                where = receps.get(inst_rule["recep"]) if inst_rule["recep"] else None
                if where is None:
                    where = rng.choice([r for r in data.open_air if r not in avoid])
                add_instance(cat, where)
        else:
            add_instance(
                cat,
                receps[rule.get("recep", "")]
                if rule.get("recep") in receps
                else rng.choice(data.open_air),
            )

    _add_clutter(state, data, rng, exclude=set(objects.values()))

    mapping = {**receps, **objects}
    goal = substitute(spec["goal_expr"], mapping)
    words = {k: data.friendly(v) for k, v in receps.items()} | dict(objects)
    if entry["lang"] == "spatial":
        target = receps["target_receptacle_name"]
        words["spatial_ref"] = rng.choice(data.raw["spatial_refs"][target])
    instruction = template
    for key in sorted(words, key=len, reverse=True):
        instruction = instruction.replace(f"`{key}`", words[key])
    return HabEpisode(
        episode_id=f"{split}/{index}",
        split=split,
        index=index,
        instruct_id=entry["instruct_id"],
        instruction=instruction,
        goal=goal,
        state=state,
        bindings=mapping,
    )


def _add_clutter(state: HabState, data: HabitatData, rng: random.Random, exclude: set[str]) -> None:
    """Distractor objects on the open-air receptacles (dataset.yaml CLUTTER sampler)."""
    limits = data.raw["max_objects_per_receptacle"]
    cats = [c for c in data.raw["categories"] if c not in exclude]
    per_recep: dict[str, int] = {}
    for loc in state.obj_loc.values():
        per_recep[loc] = per_recep.get(loc, 0) + 1
    counts: dict[str, int] = {}
    for _ in range(int(data.raw["clutter_per_episode"])):
        free = [r for r in data.open_air if per_recep.get(r, 0) < limits.get(r, 10**6)]
        where = rng.choice(free)
        cat = rng.choice(cats)
        counts[cat] = counts.get(cat, 0) + 1
        inst = f"clutter_{cat}_{counts[cat]}"
        state.obj_cat[inst] = cat
        state.obj_loc[inst] = where
        per_recep[where] = per_recep.get(where, 0) + 1


def parse_episode_id(episode_id: str) -> tuple[str, int]:
    return split_episode_id(episode_id, SPLITS)
