"""Shared by the data build scripts: write a built file, or check that the committed one is current."""

from __future__ import annotations

from pathlib import Path


def write_or_check(out: Path, text: str, check: bool) -> int:
    if check:
        same = out.exists() and out.read_text(encoding="utf-8") == text
        print("up to date" if same else f"{out} is stale; rerun without --check")
        return 0 if same else 1
    out.write_text(text, encoding="utf-8")
    print(f"wrote {out} ({len(text):,} bytes)")
    return 0
