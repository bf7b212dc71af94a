"""Command-line flags generated from an options model, and the options built back from them.

Precedence, lowest first: the model's defaults, `--config FILE` (YAML or JSON), the options a
resumed run recorded, the flags given. Flags default to "not given" (argparse.SUPPRESS), so only
what the user typed overrides; `--help` prints each field's real default.
"""

from __future__ import annotations

import argparse
import json
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from agent_runtime.errors import ConfigError

M = TypeVar("M", bound=BaseModel)
# Keys a run's config.json holds beside the options (written by the runner, not flags).
RECORD_KEYS = frozenset(
    {"schema_version", "options", "env_id", "episode_ids", "resumes", "run", "package_version"}
)


def flag_of(name: str, field: Any) -> str:
    extra = field.json_schema_extra if isinstance(field.json_schema_extra, dict) else {}
    return str(extra.get("flag") or "--" + name.replace("_", "-"))


def _shown(value: Any) -> str:
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "on" if value else "off"
    if isinstance(value, list):
        return ", ".join(map(str, value)) or "none"
    return str(value)


def _choices(annotation: Any) -> tuple[str, ...] | None:
    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    if typing.get_origin(annotation) is typing.Literal:
        return tuple(str(a) for a in typing.get_args(annotation))
    if len(args) == 1 and typing.get_origin(args[0]) is typing.Literal:
        return tuple(str(a) for a in typing.get_args(args[0]))
    return None


def _is(annotation: Any, kind: type) -> bool:
    if annotation is kind:
        return True
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        return any(_is(a, kind) for a in typing.get_args(annotation))
    return False


def _groups(model: type[BaseModel]) -> list[tuple[str, list[str]]]:
    """Fields by the class that declares them: the command's own first, then its groups."""
    seen: set[str] = set()
    out = []
    for cls in model.__mro__:
        if not (isinstance(cls, type) and issubclass(cls, BaseModel)) or cls is BaseModel:
            continue
        own = [n for n in cls.__dict__.get("__annotations__", {}) if n in model.model_fields]
        own = [n for n in own if n not in seen]
        if own:
            seen.update(own)
            title = (cls.__doc__ or cls.__name__).strip().splitlines()[0].rstrip(".")
            out.append((title, own))
    return out


def add_model_arguments(ap: argparse.ArgumentParser, model: type[BaseModel]) -> None:
    """One flag per field of `model`; values are passed to pydantic as typed (strings)."""
    for title, names in _groups(model):
        group = ap.add_argument_group(title)
        for name in names:
            _add_field(group, name, model.model_fields[name])


def _add_field(group: Any, name: str, field: Any) -> None:
    extra = field.json_schema_extra if isinstance(field.json_schema_extra, dict) else {}
    default = field.get_default(call_default_factory=True)
    description = field.description or ""
    help_text = (
        description if "(default" in description else f"{description} (default: {_shown(default)})"
    ).strip()
    kwargs: dict[str, Any] = {"dest": name, "default": argparse.SUPPRESS, "help": help_text}
    annotation = field.annotation
    if annotation is bool:
        kwargs["action"] = argparse.BooleanOptionalAction
    elif typing.get_origin(annotation) is list:
        kwargs["action"] = "append"
    else:
        choices = _choices(annotation)
        if choices is not None:
            kwargs["choices"] = choices
        if "metavar" in extra:
            kwargs["metavar"] = extra["metavar"]
    group.add_argument(flag_of(name, field), **kwargs)


def add_config_argument(ap: argparse.ArgumentParser) -> None:
    ap.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE",
        help="options from a YAML or JSON file (a run's config.json reproduces that run); "
        "flags given here override it",
    )


def read_config_file(path: Path) -> dict[str, Any]:
    """A mapping of options from YAML/JSON, or the options inside a run's config.json."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read --config {path}: {exc}") from exc
    data: Any
    try:
        data = json.loads(text)
    except (ValueError, RecursionError):
        try:
            import yaml
        except ImportError as exc:  # pragma: no cover - pyyaml ships with the dev extra
            raise ConfigError(f"--config {path} is not JSON, and pyyaml is not installed") from exc
        try:
            data = yaml.safe_load(text)
        except (yaml.YAMLError, RecursionError) as exc:
            raise ConfigError(f"--config {path} is neither JSON nor YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"--config {path} must hold a mapping of options")
    options = data.get("options")
    if "schema_version" in data and isinstance(options, dict):
        return dict(options)  # a run's config.json
    return data


def describe_errors(exc: ValidationError, model: type[BaseModel]) -> str:
    """A pydantic error as one line that names flags, not field paths."""
    parts = []
    for err in exc.errors():
        loc = [str(x) for x in err.get("loc", ())]
        name = loc[0] if loc else ""
        field = model.model_fields.get(name) or next(
            (f for f in model.model_fields.values() if f.alias == name), None
        )
        where = flag_of(name, field) if field is not None else (name or "options")
        message = str(err.get("msg", "invalid"))
        if message.startswith("Value error, "):
            message = message[len("Value error, ") :]
        got = err.get("input")
        shown = "" if not loc or isinstance(got, dict) else f" (got {got!r})"
        parts.append(f"{where}: {message}{shown}" if loc else message)
    return "; ".join(parts)


def build_options(model: type[M], given: Mapping[str, Any], *layers: Mapping[str, Any]) -> M:
    """`model` from the lower layers (config file, a resumed run) overridden by `given`."""
    merged: dict[str, Any] = {}
    for layer in layers:
        unknown = sorted(k for k in layer if k not in _names(model) and k not in RECORD_KEYS)
        if unknown:
            raise ConfigError(f"unknown option(s) in the config: {', '.join(unknown)}")
        merged.update({_field_name(model, k): v for k, v in layer.items() if k not in RECORD_KEYS})
    merged.update(given)
    try:
        return model.model_validate(merged)
    except ValidationError as exc:
        raise ConfigError(describe_errors(exc, model)) from None


def command_parser(
    prog: str, description: str | None, model: type[BaseModel]
) -> argparse.ArgumentParser:
    """A command's parser: `--config FILE` and one flag per field of its options model."""
    ap = argparse.ArgumentParser(prog=prog, description=description)
    add_config_argument(ap)
    add_model_arguments(ap, model)
    return ap


def parse_command(ap: argparse.ArgumentParser, model: type[M], argv: list[str] | None) -> M:
    """The options of one invocation: the flags given over the `--config` file."""
    args = ap.parse_args(argv)
    layers = [read_config_file(args.config)] if args.config is not None else []
    return build_options(model, given_options(args, model), *layers)


def _names(model: type[BaseModel]) -> set[str]:
    names = set(model.model_fields)
    names |= {f.alias for f in model.model_fields.values() if f.alias}
    return names


def _field_name(model: type[BaseModel], key: str) -> str:
    for name, field in model.model_fields.items():
        if field.alias == key:
            return name
    return key


def given_options(args: argparse.Namespace, model: type[BaseModel]) -> dict[str, Any]:
    """The flags the user actually gave (argparse.SUPPRESS leaves the others out)."""
    return {k: v for k, v in vars(args).items() if k in model.model_fields}


def load_json_file(path: Path, what: str) -> Any:
    """A JSON file a flag names, or a ConfigError in one line (unreadable, not JSON, too deep)."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except RecursionError as exc:
        raise ConfigError(f"cannot read {what} {path}: nested too deeply") from exc
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read {what} {path}: {exc}") from exc
