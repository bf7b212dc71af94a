"""`agent-report RUN_DIR [RUN_DIR ...]`: print the tables and write report.html."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from agent_runtime.errors import AgentRuntimeError
from agent_runtime.report import load_run, render_tables, write_html


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="agent-report",
        description="Print success, error-persistence and failure-mode tables for runs, "
        "side by side, and write a self-contained HTML report.",
    )
    ap.add_argument("runs", nargs="+", type=Path, help="run directories written by agent-run")
    ap.add_argument(
        "--out",
        type=Path,
        default=None,
        help="HTML path (default: RUN_DIR/report.html for one run, ./report.html for several)",
    )
    ap.add_argument("--no-html", action="store_true", help="print the tables only")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        labels = _labels(args.runs)
        runs = [load_run(p, label) for p, label in zip(args.runs, labels, strict=True)]
        print(render_tables(runs))
        if not args.no_html:
            out = args.out or (
                args.runs[0] / "report.html" if len(runs) == 1 else Path("report.html")
            )
            write_html(runs, out)
            print(f"\nreport: {out}")
        return 0
    except AgentRuntimeError as exc:
        print(f"agent-report: error: {exc}", file=sys.stderr)
        return 2


def _labels(paths: list[Path]) -> list[str]:
    names = [p.name or str(p) for p in paths]
    if len(set(names)) == len(names):
        return names
    return [str(p) for p in paths]
