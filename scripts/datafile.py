"""Shared by the data build scripts: write a built file, or check that the committed one is current."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def build_args(doc: str | None) -> argparse.Namespace:
    """The build scripts' options: `--shared DIR` (default ../shared/data) and `--check`."""
    ap = argparse.ArgumentParser(description=doc)
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared" / "data")
    ap.add_argument("--check", action="store_true")
    return ap.parse_args()


def render(data: dict[str, Any]) -> str:
    return json.dumps(data, indent=1, ensure_ascii=False, sort_keys=False) + "\n"


def write_or_check(out: Path, text: str, check: bool) -> int:
    if check:
        same = out.exists() and out.read_text(encoding="utf-8") == text
        print("up to date" if same else f"{out} is stale; rerun without --check")
        return 0 if same else 1
    out.write_text(text, encoding="utf-8")
    print(f"wrote {out} ({len(text):,} bytes)")
    return 0
