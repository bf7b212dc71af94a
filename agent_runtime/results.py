"""The results directory: append-only JSONL files that survive a crash and can be resumed.

`episodes.jsonl` gets one line per finished episode, flushed and fsynced as it finishes; the
episode's step lines go to `steps.jsonl` just before it. On resume, a torn last line is cut off
and step lines of episodes that never finished are dropped, so nothing is lost or duplicated.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from agent_runtime.errors import ResultsError
from agent_runtime.records import EpisodeRecord, StepRecord

EPISODES = "episodes.jsonl"
STEPS = "steps.jsonl"
ERRORS = "errors.jsonl"
CONFIG = "config.json"
SUMMARY = "summary.json"

# Options that change what an episode means; a resumed run must match them.
RESUME_KEYS = (
    "env",
    "policy",
    "inject_failures",
    "seed",
    "prompt",
    "schema",
    "name_policy",
    "repair",
)


def _truncate_torn_tail(path: Path) -> None:
    """Cut a partial last line (a crash mid-write) so appends start on a fresh line."""
    if not path.exists() or path.stat().st_size == 0:
        return
    data = path.read_bytes()
    if data.endswith(b"\n"):
        return
    cut = data.rfind(b"\n") + 1
    with path.open("r+b") as fh:
        fh.truncate(cut)


def read_jsonl(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    rows = []
    for line in path.read_text(encoding="utf-8").splitlines():
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line))
        except ValueError:
            continue  # a torn line from a crash
    return rows


class ResultsDir:
    def __init__(self, path: Path) -> None:
        self.path = path

    def prepare(self, config: dict[str, Any], resume: bool) -> set[str]:
        """Create or reopen the directory; return the ids of episodes already finished."""
        self.path.mkdir(parents=True, exist_ok=True)
        episodes = self.path / EPISODES
        if not resume:
            if episodes.exists() and episodes.stat().st_size > 0:
                raise ResultsError(
                    f"{self.path} already holds results; "
                    "pass --resume to continue it or choose another --out"
                )
            for name in (EPISODES, STEPS, ERRORS):
                (self.path / name).write_text("", encoding="utf-8")
            self._write_json(CONFIG, config)
            return set()
        old_path = self.path / CONFIG
        if old_path.exists():
            old = json.loads(old_path.read_text(encoding="utf-8"))
            diff = [k for k in RESUME_KEYS if old.get(k) != config.get(k)]
            if diff:
                raise ResultsError(
                    f"cannot resume {self.path}: options differ from the original run: "
                    + ", ".join(f"{k} was {old.get(k)!r}, now {config.get(k)!r}" for k in diff)
                )
        self._write_json(CONFIG, config)
        for name in (EPISODES, STEPS, ERRORS):
            _truncate_torn_tail(self.path / name)
        finished = {row["episode_id"] for row in read_jsonl(episodes)}
        self._drop_orphan_steps(finished)
        return finished

    def _drop_orphan_steps(self, finished: set[str]) -> None:
        steps = self.path / STEPS
        rows = read_jsonl(steps)
        kept = [r for r in rows if r.get("episode_id") in finished]
        if len(kept) != len(rows):
            tmp = steps.with_suffix(".tmp")
            with tmp.open("w", encoding="utf-8") as fh:
                fh.writelines(json.dumps(r, ensure_ascii=False) + "\n" for r in kept)
                fh.flush()
                os.fsync(fh.fileno())
            tmp.replace(steps)

    def _append(self, name: str, lines: list[str]) -> None:
        with (self.path / name).open("a", encoding="utf-8") as fh:
            fh.writelines(lines)
            fh.flush()
            os.fsync(fh.fileno())

    def write_episode(self, record: EpisodeRecord, steps: list[StepRecord]) -> None:
        self._append(STEPS, [s.model_dump_json() + "\n" for s in steps])
        self._append(EPISODES, [record.model_dump_json() + "\n"])

    def write_error(self, episode_id: str, error: str) -> None:
        self._append(ERRORS, [json.dumps({"episode_id": episode_id, "error": error}) + "\n"])

    def episodes(self) -> list[EpisodeRecord]:
        return [EpisodeRecord.model_validate(r) for r in read_jsonl(self.path / EPISODES)]

    def write_summary(self, summary: dict[str, Any]) -> None:
        self._write_json(SUMMARY, summary)

    def _write_json(self, name: str, obj: dict[str, Any]) -> None:
        tmp = self.path / (name + ".tmp")
        tmp.write_text(json.dumps(obj, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")
        tmp.replace(self.path / name)
