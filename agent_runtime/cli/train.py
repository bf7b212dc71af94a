"""`agent-train`: supervised fine-tuning of a policy on agent-synth's LLaMA-Factory dataset,
into a checkpoint `agent-run --policy vllm --model OUT` and `agent-serve` load directly."""

from __future__ import annotations

import argparse
import hashlib
import logging
import sys
from pathlib import Path
from typing import Any

from agent_runtime import logs
from agent_runtime.cli_args import command_parser, parse_command
from agent_runtime.errors import AgentRuntimeError, ConfigError
from agent_runtime.options.train import TrainOptions
from agent_runtime.train import data, outdir

PROG = "agent-train"


def parser() -> argparse.ArgumentParser:
    return command_parser(PROG, __doc__, TrainOptions)


def parse_options(argv: list[str] | None = None) -> TrainOptions:
    return parse_command(parser(), TrainOptions, argv)


def base_model(name: str) -> tuple[str, dict[str, Any]]:
    """The base model's folder (embedded names fetched) and what identifies it: the sha256 of
    its config.json and the names and sizes of its weight files (hashing gigabytes of weights
    on every resume would cost more than it protects)."""
    from agent_runtime.models import resolve_model

    path = resolve_model(name)
    folder = Path(path)
    if not folder.is_dir():  # a Hugging Face id: transformers resolves it
        return path, {"id": path}
    config = folder / "config.json"
    if not config.is_file():
        raise ConfigError(f"--model {name}: {folder} has no config.json")
    weights = {
        p.name: p.stat().st_size
        for p in sorted(folder.iterdir())
        if p.suffix in (".safetensors", ".bin") and p.is_file()
    }
    return path, {
        "config_sha256": hashlib.sha256(config.read_bytes()).hexdigest(),
        "weights": weights,
    }


def _say(message: str) -> None:
    print(f"{PROG}: {message}", file=sys.stderr, flush=True)


def run(opts: TrainOptions) -> tuple[str, dict[str, Any]]:
    """Check everything, then train (or resume); returns the plan state and training.json."""
    dataset = data.load(opts.data, opts.dataset or None)
    chats = data.select(dataset.chats, opts.max_examples, opts.seed)
    hashes = data.file_hashes(dataset)
    model_path, identity = base_model(opts.model)
    rec = outdir.record(opts, hashes, identity)
    rec["data"] = {
        "folder": str(dataset.folder),
        "datasets": dataset.names,
        "examples_in_data": len(dataset.chats),
    }
    rec["base_model_path"] = model_path
    plan = outdir.plan(opts.out, rec)
    if plan.state == "done":
        return "done", plan.done or {}
    from agent_runtime.train import trainer

    trainer.check_dependencies()
    tokenizer = trainer.tokenizer_of(model_path)
    lengths = trainer.token_lengths(chats, tokenizer, opts)
    kept = [c for c, n in zip(chats, lengths, strict=True) if n <= opts.max_length]
    too_long = len(chats) - len(kept)
    if not kept:
        raise ConfigError(
            f"every example is longer than --max-length {opts.max_length} tokens "
            f"(shortest {min(lengths)})"
        )
    rec["data"].update(
        {
            "examples": len(kept),
            "left_out_longer_than_max_length": too_long,
            "tokens": {
                "min": min(lengths),
                "max": max(lengths),
                "total_kept": sum(n for n in lengths if n <= opts.max_length),
            },
        }
    )
    steps_per_epoch = -(-len(kept) // opts.batch_size)
    total = opts.max_steps or max(1, int(round(steps_per_epoch * opts.epochs)))
    where = f"resuming from {plan.checkpoint.name}" if plan.checkpoint else "from the start"
    _say(
        f"{len(kept)} examples ({too_long} longer than {opts.max_length} tokens left out), "
        f"{opts.method} fine-tuning of {opts.model}, about {total} steps of {opts.batch_size}, "
        f"{where if plan.state == 'resume' else 'new run'} -> {opts.out}"
    )
    if opts.dry_run:
        return "dry-run", {}
    opts.out.mkdir(parents=True, exist_ok=True)
    outdir.start(opts.out, rec, plan.state)
    result = trainer.train(opts, kept, model_path, tokenizer, plan.checkpoint, _say)
    result["left_out_longer_than_max_length"] = too_long
    outdir.write_json(opts.out / outdir.DONE_FILE, result)
    return plan.state, result


def main(argv: list[str] | None = None) -> int:
    logs.configure()
    try:
        opts = parse_options(argv)
        logs.configure(opts.log_level, opts.log_json)
        if opts.log_level not in ("debug", "info"):
            for name in ("transformers", "trl", "datasets", "peft"):
                logging.getLogger(name).setLevel(logging.ERROR)
        state, result = run(opts)
    except AgentRuntimeError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    if state == "dry-run":
        return 0
    if state == "done":
        print(f"already trained: {opts.out} ({result.get('steps')} steps); nothing to do")
        return 0
    first, last = result.get("first_loss"), result.get("last_loss")
    losses = f", loss {first:.4f} -> {last:.4f}" if first is not None and last is not None else ""
    print(
        f"trained {result['examples']} examples, {result['steps']} steps in "
        f"{result['seconds']:.0f} s{losses}"
    )
    print(f"checkpoint: {opts.out}  (agent-run --policy vllm --model {opts.out})")
    return 0
