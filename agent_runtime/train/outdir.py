"""The output folder of `agent-train`: what it was trained from, where a run can resume, and
whether it is finished.

    OUT/train_config.json   options, sha256 of every dataset file, the base model, provenance
    OUT/checkpoints/        the trainer's resumable checkpoints (removed when finished unless
                            --keep-checkpoints)
    OUT/train_log.jsonl     one line per logged step (loss, learning rate, epoch)
    OUT/training.json       written last: the run is finished (steps, losses, timings)
    OUT/config.json, OUT/model.safetensors, tokenizer files, chat template
                            the checkpoint itself (`agent-run --policy vllm --model OUT`)

Rerunning with the same options and data resumes from the last trainer checkpoint or reports
that the run is finished; other options or other data with the same folder are refused.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agent_runtime import provenance
from agent_runtime.errors import ConfigError, ResultsError
from agent_runtime.options.train import TrainOptions

CONFIG_FILE = "train_config.json"
DONE_FILE = "training.json"
LOG_FILE = "train_log.jsonl"
CHECKPOINTS = "checkpoints"
SCHEMA_VERSION = 1


@dataclass(frozen=True)
class Plan:
    """What to do with the output folder: start, resume from `checkpoint`, or nothing."""

    state: str  # "new" | "resume" | "done"
    checkpoint: Path | None = None
    done: dict[str, Any] | None = None


def fingerprint(opts: TrainOptions, hashes: dict[str, str], base: dict[str, Any]) -> dict[str, Any]:
    """What makes the checkpoint what it is: a resumed run must match it exactly."""
    options = opts.saved()
    return {
        "options": {k: options[k] for k in TrainOptions.resume_fields() if k in options},
        "data": hashes,
        "base_model": base,
    }


def record(opts: TrainOptions, hashes: dict[str, str], base: dict[str, Any]) -> dict[str, Any]:
    return {
        "schema_version": SCHEMA_VERSION,
        "options": opts.saved(),
        "fingerprint": fingerprint(opts, hashes, base),
        "run": {**provenance.environment(), "started_at": provenance.now()},
    }


def _differences(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    diffs = []
    old_opts, new_opts = old.get("options", {}), new["options"]
    for key in sorted(set(old_opts) | set(new_opts)):
        if old_opts.get(key) != new_opts.get(key):
            flag = "--" + key.replace("_", "-")
            diffs.append(f"{flag} {old_opts.get(key)!r} -> {new_opts.get(key)!r}")
    if old.get("data") != new["data"]:
        changed = sorted(
            n
            for n in set(old.get("data", {})) | set(new["data"])
            if old.get("data", {}).get(n) != new["data"].get(n)
        )
        diffs.append(f"data files differ ({', '.join(changed)})")
    if old.get("base_model") != new["base_model"]:
        diffs.append("the base model differs")
    return diffs


def _read(path: Path) -> dict[str, Any]:
    try:
        value = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ResultsError(f"{path} is unreadable ({exc}); choose another --out") from exc
    if not isinstance(value, dict):
        raise ResultsError(f"{path} is not a training record; choose another --out")
    return value


def plan(out: Path, rec: dict[str, Any]) -> Plan:
    """Check `out` against the record of this invocation (read-only)."""
    config = out / CONFIG_FILE
    if not config.exists():
        if out.exists() and any(out.iterdir()):
            raise ResultsError(
                f"--out {out} is not empty and holds no {CONFIG_FILE}; choose another --out"
            )
        return Plan("new")
    old = _read(config)
    if int(old.get("schema_version", 0)) > SCHEMA_VERSION:
        raise ResultsError(f"{config} was written by a newer agent-train; upgrade to resume it")
    diffs = _differences(old.get("fingerprint", {}), rec["fingerprint"])
    if diffs:
        raise ConfigError(
            f"--out {out} was trained with other options or data ({'; '.join(diffs)}); "
            "choose another --out"
        )
    if (out / DONE_FILE).exists():
        return Plan("done", done=_read(out / DONE_FILE))
    return Plan("resume", checkpoint=last_checkpoint(out / CHECKPOINTS))


def last_checkpoint(folder: Path) -> Path | None:
    """The newest complete trainer checkpoint (`checkpoint-<step>` with its trainer state)."""
    if not folder.is_dir():
        return None
    found = []
    for path in folder.glob("checkpoint-*"):
        step = path.name.removeprefix("checkpoint-")
        if step.isdigit() and (path / "trainer_state.json").is_file():
            found.append((int(step), path))
    return max(found)[1] if found else None


def write_json(path: Path, value: dict[str, Any]) -> None:
    """Written beside and renamed over, so a reader never sees half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(value, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def start(out: Path, rec: dict[str, Any], state: str) -> None:
    """Write the record of a new run; a resumed run keeps its first record and notes the
    resume."""
    if state == "new":
        write_json(out / CONFIG_FILE, {**rec, "resumes": []})
        return
    old = _read(out / CONFIG_FILE)
    old.setdefault("resumes", []).append(
        {"at": provenance.now(), "options": rec["options"], "run": rec["run"]}
    )
    write_json(out / CONFIG_FILE, old)
