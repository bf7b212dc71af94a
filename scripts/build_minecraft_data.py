"""Build `adapters/vab_minecraft/data/{recipes,tasks}.json` from the VAB-Minecraft assets in ../shared/data.

    python scripts/build_minecraft_data.py [--shared ../shared/data] [--check]

Inputs (VAB `src/server/tasks/minecraft/vab_minecraft_src/jarvis/assets/`, ENV_REFERENCE §6.7):
`recipes/*.json` (866 recipes, kept verbatim), `tag_items.json` (142 tags), `mc_constants.1.16.json`
(only the stack sizes that differ from 64), `tasks/formated_tasks_v1.3.json` (the 116 test tasks,
minus their unused `step_rewards` field), `step_rewards.json` (the entries of the 116 task names),
`ingredients.json` (the init_command bundles, parsed into counts and positions), `spawn.json` (the
spawn points of the biomes the tasks use) and `skill.json` (STEVE-1 prompts per item).
`--check` exits non-zero when a committed file differs from a fresh build.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path
from typing import Any

from datafile import build_args, write_or_check

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "adapters" / "vab_minecraft" / "data"
PREFIX = "minecraft:"

# Blocks that an ingredients.json /fill lays as support (soil, the water channel's bed) or clears
# (air); they are not resources the bundle offers. Water is kept as a flag (bucket filling).
SUPPORT_BLOCKS = {"air", "dirt", "grass_block", "sand", "farmland"}

_REL = r"~(-?\d*)"
_SUMMON = re.compile(rf"^/summon (\S+) {_REL} {_REL} {_REL}(?: (.*))?$")
_FILL = re.compile(rf"^/fill {_REL} {_REL} {_REL} {_REL} {_REL} {_REL} (\S+)$")
_ITEM = re.compile(r'id:"minecraft:([a-z_]+)",Count:(\d+)')


def _strip(name: str) -> str:
    return name[len(PREFIX) :] if name.startswith(PREFIX) else name


def _off(text: str) -> int:
    return int(text) if text not in ("", "-") else 0


def parse_bundle(commands: list[str]) -> dict[str, Any]:
    """Counts and centre of one ingredients.json bundle (relative to the spawn point)."""
    mobs: dict[str, int] = {}
    items: dict[str, int] = {}
    blocks: dict[str, int] = {}
    points: list[tuple[int, int]] = []
    water = strength = False
    for cmd in commands:
        if m := _SUMMON.match(cmd):
            entity, x, _, z, nbt = m.groups()
            points.append((_off(x), _off(z)))
            if entity == "item":
                im = _ITEM.search(nbt or "")
                if im is None:
                    raise ValueError(f"unparsed item summon: {cmd}")
                items[im.group(1)] = items.get(im.group(1), 0) + int(im.group(2))
            else:
                mob = _strip(entity)
                mobs[mob] = mobs.get(mob, 0) + 1
        elif m := _FILL.match(cmd):
            x1, y1, z1, x2, y2, z2 = (_off(g) for g in m.groups()[:6])
            block = _strip(m.group(7)).split("[")[0]
            if block == "water":
                water = True
            if block in SUPPORT_BLOCKS or block == "water":
                continue
            volume = (abs(x2 - x1) + 1) * (abs(y2 - y1) + 1) * (abs(z2 - z1) + 1)
            blocks[block] = blocks.get(block, 0) + volume
            points.append(((x1 + x2) // 2, (z1 + z2) // 2))
        elif cmd.startswith("/effect give @a minecraft:strength"):
            strength = True
        elif not cmd.startswith(("/difficulty", "/forceload")):
            raise ValueError(f"unparsed init command: {cmd}")
    centre = [0, 0]
    if points:
        centre = [
            round(sum(p[0] for p in points) / len(points)),
            round(sum(p[1] for p in points) / len(points)),
        ]
    return {
        "mobs": mobs,
        "items": items,
        "blocks": blocks,
        "water": water,
        "strength": strength,
        "centre": centre,
    }


def clean_arena(commands: list[str]) -> dict[str, list[int]]:
    """The x/z box the `clean` bundle empties (its /fill ... minecraft:air commands)."""
    xs: list[int] = []
    zs: list[int] = []
    for cmd in commands:
        m = _FILL.match(cmd)
        if m and m.group(7) == "minecraft:air":
            x1, _, z1, x2, _, z2 = (_off(g) for g in m.groups()[:6])
            xs += [x1, x2]
            zs += [z1, z2]
    return {"x": [min(xs), max(xs)], "z": [min(zs), max(zs)]}


def build(shared: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    src = shared / "vab_minecraft"
    recipes = {p.stem: json.loads(p.read_text()) for p in sorted((src / "recipes").glob("*.json"))}
    tags_raw = json.loads((src / "tag_items.json").read_text())
    tags = {_strip(k): [_strip(m) for m in v] for k, v in tags_raw.items()}
    constants = json.loads((src / "mc_constants.1.16.json").read_text())
    stack_sizes = {i["type"]: i["stackSize"] for i in constants["items"] if i["stackSize"] != 64}
    recipe_data = {
        "_source": "built by scripts/build_minecraft_data.py from ../shared/data/vab_minecraft "
        "(recipes/*.json verbatim; tag_items.json with the 'minecraft:' prefix dropped; "
        "stack sizes other than 64 from mc_constants.1.16.json)",
        "recipes": recipes,
        "tags": tags,
        "stack_sizes": dict(sorted(stack_sizes.items())),
    }

    tasks_raw = json.loads((src / "formated_tasks_v1.3.json").read_text())
    tasks = [
        {
            "group": t["group"],
            "task": t["task"],
            "biome": t["env"]["biome"],
            "mobs": t["env"]["mobs"],
            "init_inventory": t["env"]["init_inventory"],
            "task_obj": t["task_obj"],
            "init_command": t.get("init_command", []),
        }
        for t in tasks_raw
    ]
    names = {t["task"] for t in tasks}
    step_rewards_raw = json.loads((src / "step_rewards.json").read_text())
    step_rewards = {k: v for k, v in step_rewards_raw.items() if _strip(k) in names}
    ingredients = json.loads((src / "ingredients.json").read_text())
    used = sorted({c for t in tasks for c in t["init_command"]})
    bundles = {name: parse_bundle(ingredients[name]) for name in used}
    biomes = sorted({t["biome"] for t in tasks})
    spawns = {
        b: [
            {"seed": s["seed"], "pos": s["player_pos"]}
            for s in json.loads((src / "spawn.json").read_text())
            if s["biome"] == b
        ]
        for b in biomes
    }
    skills = {
        k: [s["text"] for s in v] for k, v in json.loads((src / "skill.json").read_text()).items()
    }
    task_data = {
        "_source": "built by scripts/build_minecraft_data.py from ../shared/data/vab_minecraft "
        "(tasks/formated_tasks_v1.3.json, step_rewards.json, ingredients.json, spawn.json, skill.json)",
        "tasks": tasks,
        "step_rewards": step_rewards,
        "clean_arena": clean_arena(ingredients["clean"]),
        "bundles": bundles,
        "spawns": spawns,
        "skills": skills,
    }
    return recipe_data, task_data


def render(data: dict[str, Any]) -> str:
    """One top-level key per line group and one entry per line: small, and diffable."""
    lines = ["{"]
    keys = list(data)
    for i, key in enumerate(keys):
        value = data[key]
        end = "," if i < len(keys) - 1 else ""
        if isinstance(value, dict) and value and key != "clean_arena":
            lines.append(f"{json.dumps(key)}: {{")
            entries = list(value.items())
            for j, (k, v) in enumerate(entries):
                sep = "," if j < len(entries) - 1 else ""
                lines.append(f"{json.dumps(k)}: {json.dumps(v, separators=(',', ':'))}{sep}")
            lines.append("}" + end)
        elif isinstance(value, list) and value:
            lines.append(f"{json.dumps(key)}: [")
            for j, v in enumerate(value):
                sep = "," if j < len(value) - 1 else ""
                lines.append(json.dumps(v, separators=(",", ":")) + sep)
            lines.append("]" + end)
        else:
            lines.append(f"{json.dumps(key)}: {json.dumps(value, separators=(',', ':'))}{end}")
    lines.append("}")
    return "\n".join(lines) + "\n"


def main() -> int:
    args = build_args(__doc__)
    recipe_data, task_data = build(args.shared)
    if not args.check:
        OUT.mkdir(parents=True, exist_ok=True)
    rc = write_or_check(OUT / "recipes.json", render(recipe_data), args.check)
    return max(rc, write_or_check(OUT / "tasks.json", render(task_data), args.check))


if __name__ == "__main__":
    sys.exit(main())
