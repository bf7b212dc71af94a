"""The synthesis run: episodes concurrently, results appended per episode, resumable."""

from __future__ import annotations

import asyncio
import hashlib
import json
import os
import random
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from agent_runtime.envs import resolve_env
from agent_runtime.errors import ResultsError
from agent_runtime.formats import format_of
from agent_runtime.results import read_jsonl
from agent_runtime.synth.examples import (
    example_line,
    read_examples,
    write_llama_factory,
    write_openai_jsonl,
)


@dataclass
class SynthConfig:
    env: str
    episode_ids: list[str]
    out_dir: Path
    rho: float = 0.5
    guidance: bool = True
    layout: str = "serving"  # serving | paper
    source: str = "expert"  # expert | record
    concurrency: int = 4
    seed: int = 0
    resume: bool = False
    n_shot: int = 10  # in-context examples of the serving prompt (EmbodiedBench envs)
    description: dict[str, Any] = field(default_factory=dict)


def _rng(seed: int, episode_id: str) -> random.Random:
    return random.Random(
        int.from_bytes(hashlib.sha256(f"synth:{seed}:{episode_id}".encode()).digest()[:8], "big")
    )


def _append(path: Path, lines: list[str]) -> None:
    with path.open("a", encoding="utf-8") as fh:
        fh.writelines(lines)
        fh.flush()
        os.fsync(fh.fileno())


async def synthesize(
    config: SynthConfig,
    annotator: Any,
    injector: Any,
    on_done: Callable[[int], object] | None = None,
) -> dict[str, Any]:
    """Run the synthesis; each episode is the env's format's (`Format.synthesize_episode`), with
    the annotator and injector that format made (`Format.synth_roles`)."""
    out = config.out_dir
    out.mkdir(parents=True, exist_ok=True)
    episodes_file, examples_file, rejections_file = (
        out / "episodes.jsonl",
        out / "examples.jsonl",
        out / "rejections.jsonl",
    )
    if not config.resume and episodes_file.exists() and episodes_file.stat().st_size:
        raise ResultsError(
            f"{out} already holds a synthesis run; pass --resume or choose another --out"
        )
    if not config.resume:
        for path in (episodes_file, examples_file, rejections_file):
            path.write_text("", encoding="utf-8")
    done = {r["episode_id"] for r in read_jsonl(episodes_file)}
    # Drop example lines of an episode that was cut off before its episode line.
    kept = [e for e in read_examples(examples_file) if e.episode_id in done]
    examples_file.write_text("".join(example_line(e) for e in kept), encoding="utf-8")
    (out / "config.json").write_text(
        json.dumps(config.description, indent=2) + "\n", encoding="utf-8"
    )
    gate, lock = asyncio.Semaphore(max(1, config.concurrency)), asyncio.Lock()
    fmt = format_of(config.env)

    async def one(episode_id: str) -> None:
        async with gate:
            summary, examples, rejections = await fmt.synthesize_episode(
                config, episode_id, annotator, injector, _rng(config.seed, episode_id)
            )
        async with lock:
            _append(rejections_file, [json.dumps(asdict(r)) + "\n" for r in rejections.items])
            _append(examples_file, [example_line(e) for e in examples])
            _append(episodes_file, [json.dumps(summary) + "\n"])
        if on_done is not None:
            on_done(1)

    await asyncio.gather(*(one(e) for e in dict.fromkeys(config.episode_ids) if e not in done))
    return export(config)


def export(config: SynthConfig) -> dict[str, Any]:
    out = config.out_dir
    examples = read_examples(out / "examples.jsonl")
    name = f"infuser_{resolve_env(config.env).prompt_family}"
    write_llama_factory(examples, out / "llamafactory", name)
    write_openai_jsonl(examples, out / "openai_finetune.jsonl")
    episodes = read_jsonl(out / "episodes.jsonl")
    rejections = read_jsonl(out / "rejections.jsonl")
    failures = [e for e in examples if e.kind == "failure"]
    stats = {
        # Appendix D reports trajectories, steps and failure trajectories per environment.
        "env": resolve_env(config.env).env_id,
        "trajectories": sum(1 for e in episodes if not e.get("skipped")),
        "skipped_trajectories": sum(1 for e in episodes if e.get("skipped")),
        "steps": sum(e["steps"] for e in episodes if not e.get("skipped")),
        "success_examples": sum(1 for e in examples if e.kind == "success"),
        "failure_examples": len(failures),
        "failure_kinds": dict(Counter(e.meta.get("failure_kind") for e in failures)),
        "failed_actions_that_failed": sum(
            1 for e in failures if not e.meta.get("failed_action_succeeded")
        ),
        "annotation_sources": dict(Counter(e.meta.get("annotation") for e in examples)),
        "rejections": dict(
            Counter(f"{r['stage']}: {r['reason'].split(':')[0]}" for r in rejections)
        ),
        "rho": config.rho,
        "guidance": config.guidance,
        "layout": config.layout,
    }
    (out / "stats.json").write_text(json.dumps(stats, indent=2) + "\n", encoding="utf-8")
    return stats
