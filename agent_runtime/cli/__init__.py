"""The commands, one module each, every one built from its options model (agent_runtime.options):
`agent-run` (run.py), `agent-prompt` (prompt.py), `agent-report` (report.py), `agent-synth`
(synth.py), `agent-train` (train.py), `agent-model` (model.py). `agent-serve` is the server's
own (agent_runtime.serving).
"""

from agent_runtime.cli.prompt import parse_prompt_options, prompt_main, prompt_parser
from agent_runtime.cli.run import (
    format_summary,
    incomplete_line,
    parse_run_options,
    run_main,
    run_parser,
)

__all__ = [
    "format_summary",
    "incomplete_line",
    "parse_prompt_options",
    "parse_run_options",
    "prompt_main",
    "prompt_parser",
    "run_main",
    "run_parser",
]
