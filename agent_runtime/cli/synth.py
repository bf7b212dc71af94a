"""`agent-synth`: INFUSER failure-recovery training data from a simulator's expert trajectories."""

from __future__ import annotations

import argparse
import asyncio
import os
import sys
from pathlib import Path
from typing import Any

from agent_runtime import logs
from agent_runtime.cli_args import command_parser, parse_command
from agent_runtime.envs import episode_ids, resolve_env
from agent_runtime.errors import AgentRuntimeError
from agent_runtime.formats import format_of
from agent_runtime.options import SynthOptions
from agent_runtime.policies import make_policy
from agent_runtime.synth.cache import CachedPolicy
from agent_runtime.synth.pipeline import SynthConfig, synthesize


def parser() -> argparse.ArgumentParser:
    return command_parser("agent-synth", __doc__, SynthOptions)


def parse_options(argv: list[str] | None = None) -> SynthOptions:
    return parse_command(parser(), SynthOptions, argv)


def _cache_dir(args: SynthOptions) -> Path:
    if args.cache is not None:
        return Path(args.cache)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "infuser-runtime" / "llm-cache"


async def _run(args: SynthOptions) -> dict[str, Any]:
    info = resolve_env(args.env)
    llm: CachedPolicy | None = None
    if "llm" in (args.annotator, args.injector):
        inner = make_policy(
            "openai",
            model=args.model,
            base_url=args.base_url,
            api_key=args.api_key or os.environ.get("OPENAI_API_KEY"),
        )
        llm = CachedPolicy(inner, _cache_dir(args))
    annotator, injector = format_of(info.env_id).synth_roles(args, llm)
    config = SynthConfig(
        env=info.env_id,
        episode_ids=episode_ids(info, args.episodes, args.split),
        out_dir=args.out,
        rho=args.rho,
        guidance=args.guidance == "expert",
        layout=args.layout,
        source=args.source,
        concurrency=args.concurrency,
        seed=args.seed,
        resume=args.resume,
        n_shot=args.n_shot,
        description=args.saved(),
    )
    bar = None
    if args.progress and sys.stderr.isatty():  # a log file gets no progress lines
        from tqdm import tqdm

        bar = tqdm(
            total=len(config.episode_ids), desc=f"{args.env} synthesis", unit="ep", file=sys.stderr
        )
    try:
        stats = await synthesize(config, annotator, injector, bar.update if bar else None)
    finally:
        if bar is not None:
            bar.close()
        if llm is not None:
            await llm.aclose()
    if llm is not None:
        stats["llm_calls"] = {"made": llm.misses, "cached": llm.hits}
    return stats


def main(argv: list[str] | None = None) -> int:
    logs.configure()
    try:
        args = parse_options(argv)
        logs.configure(args.log_level, args.log_json)
        stats = asyncio.run(_run(args))
    except AgentRuntimeError as exc:
        print(f"agent-synth: error: {exc}", file=sys.stderr)
        return 2
    print(
        f"{stats['trajectories']} trajectories ({stats['steps']} steps): "
        f"{stats['success_examples']} success and {stats['failure_examples']} failure examples; "
        f"failure kinds {stats['failure_kinds']}"
    )
    if "llm_calls" in stats:
        calls = stats["llm_calls"]
        print(f"LLM calls: {calls['made']} made, {calls['cached']} from the cache")
    if stats["rejections"]:
        print(f"rejected: {stats['rejections']}")
    out = args.out
    print(f"written: {out}/llamafactory/, {out}/openai_finetune.jsonl, {out}/stats.json")
    return 0
