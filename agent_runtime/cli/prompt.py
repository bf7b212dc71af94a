"""`agent-prompt`: print the exact prompt of one call (the env's format prints it).

Their flags come from the options models (`agent_runtime.options`).
"""

from __future__ import annotations

import argparse
import sys

from agent_runtime.cli_args import command_parser, parse_command
from agent_runtime.envs import (
    check_episode_id,
    resolve_env,
)
from agent_runtime.errors import (
    AgentRuntimeError,
)
from agent_runtime.formats import get_format
from agent_runtime.options import PromptCommandOptions


def prompt_parser() -> argparse.ArgumentParser:
    return command_parser(
        "agent-prompt", "Print the exact prompt text of one call.", PromptCommandOptions
    )


def parse_prompt_options(argv: list[str] | None = None) -> PromptCommandOptions:
    return parse_command(prompt_parser(), PromptCommandOptions, argv)


def prompt_main(argv: list[str] | None = None) -> int:
    try:
        args = parse_prompt_options(argv)
        info = resolve_env(args.env)
        if args.episode_id is not None:
            check_episode_id(info, args.episode_id)
        sys.stdout.write(get_format(info.format).print_prompt(args, info.env_id))
        sys.stdout.flush()
        return 0
    except AgentRuntimeError as exc:
        print(f"agent-prompt: error: {exc}", file=sys.stderr)
        return 2
