"""Environment names the CLI accepts, resolved to gymnasium ids without importing adapters here.

The table is collected on first use from every adapter package's `ENVS` (light `__init__`
modules: no simulator is imported; `agent_runtime.adapters` gathers them) and from installed
plugins' `infuser_runtime.envs` entry points (each a sequence of `EnvInfo`), so adding a
benchmark touches its own folder only. `make_env` imports the env's module and registers its
entry point with gymnasium at call time, so the core never imports an adapter at module level.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import inspect
import json
from collections.abc import Iterator, MutableMapping
from typing import Any

import gymnasium
from gymnasium.envs.registration import load_env_creator

from agent_runtime.envinfo import EnvInfo
from agent_runtime.errors import ConfigError, UnknownEnvironment

__all__ = [
    "ENVS",
    "EnvInfo",
    "PLUGIN_GROUP",
    "available_episodes",
    "check_env_kwargs",
    "check_episode_id",
    "episode_ids",
    "known_names",
    "make_env",
    "parse_episode_id",
    "resolve_env",
]

PLUGIN_GROUP = "infuser_runtime.envs"


def _discover() -> Iterator[EnvInfo]:
    from agent_runtime.adapters import ENVS as in_tree

    yield from in_tree
    for entry in importlib.metadata.entry_points(group=PLUGIN_GROUP):
        yield from entry.load()


class _EnvTable(MutableMapping[str, EnvInfo]):
    """Env id -> EnvInfo, filled from the adapters on first use."""

    def __init__(self) -> None:
        self._data: dict[str, EnvInfo] | None = None

    def _table(self) -> dict[str, EnvInfo]:
        if self._data is None:
            self._data = {info.env_id: info for info in _discover()}
        return self._data

    def __getitem__(self, key: str) -> EnvInfo:
        return self._table()[key]

    def __setitem__(self, key: str, value: EnvInfo) -> None:
        self._table()[key] = value

    def __delitem__(self, key: str) -> None:
        del self._table()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._table())

    def __len__(self) -> int:
        return len(self._table())


ENVS: MutableMapping[str, EnvInfo] = _EnvTable()


def _aliases() -> dict[str, str]:
    return {alias: info.env_id for info in ENVS.values() for alias in info.aliases}


def known_names() -> list[str]:
    return sorted([*_aliases(), *ENVS])


def resolve_env(name: str) -> EnvInfo:
    env_id = _aliases().get(name, name)
    if env_id not in ENVS:
        raise UnknownEnvironment(name, known_names())
    return ENVS[env_id]


def make_env(name: str, **kwargs: Any) -> gymnasium.Env[Any, Any]:
    info = _registered(name)
    return gymnasium.make(info.env_id, **kwargs)


def _registered(name: str) -> EnvInfo:
    """The env's info, its module imported and its id registered with gymnasium."""
    info = resolve_env(name)
    importlib.import_module(info.module)
    info.register()
    if info.env_id not in gymnasium.registry:
        raise ConfigError(f"{info.env_id}: neither an entry point nor {info.module} registers it")
    return info


# Constructor annotations (strings under `from __future__ import annotations`) checked up front.
_SIMPLE_TYPES: dict[str, tuple[type, ...]] = {
    "bool": (bool,),
    "int": (int,),
    "float": (int, float),
    "str": (str,),
}


def check_env_kwargs(name: str, kwargs: dict[str, Any]) -> None:
    """ConfigError, before any episode runs, for a keyword the env's constructor does not take
    (an env that takes **kwargs, e.g. a real-simulator wrapper, accepts any)."""
    if not kwargs:
        return
    info = _registered(name)
    entry = gymnasium.spec(info.env_id).entry_point
    factory: Any = load_env_creator(entry) if isinstance(entry, str) else entry
    params = inspect.signature(factory).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return
    accepted = [n for n, p in params.items() if p.kind is not inspect.Parameter.VAR_POSITIONAL]
    unknown = sorted(set(kwargs) - set(accepted))
    if unknown:
        raise ConfigError(
            f"{info.env_id} takes no option {', '.join(map(repr, unknown))}; "
            f"it takes: {', '.join(accepted)}"
        )
    for key, value in kwargs.items():
        annotation = params[key].annotation
        wanted = _SIMPLE_TYPES.get(annotation if isinstance(annotation, str) else "")
        # bool is an int subclass: an int option must not take true/false, nor a bool one 1
        if wanted is not None and (
            not isinstance(value, wanted) or (isinstance(value, bool) and bool not in wanted)
        ):
            raise ConfigError(
                f"{info.env_id} option {key!r} is {annotation}; got {json.dumps(value)}"
            )


def parse_episode_id(episode_id: str, splits: tuple[str, ...]) -> tuple[str, int]:
    """`'<split>/<index>'` -> (split, index); ValueError naming the splits otherwise."""
    split, _, index = str(episode_id).partition("/")
    if split not in splits or not index.isdigit():
        raise ValueError(
            f"episode id must be '<split>/<index>' with split in {', '.join(splits)}; "
            f"got {episode_id!r}"
        )
    return split, int(index)


def available_episodes(info: EnvInfo, split: str = "all") -> int:
    """How many episodes `split` ('all' for every split) of the env holds."""
    if split == "all":
        return info.episodes_per_split * len(info.splits)
    if split not in info.splits:
        raise ConfigError(
            f"unknown split {split!r} for {info.env_id}; known: {', '.join(info.splits)}, all"
        )
    return info.episodes_per_split


def episode_ids(info: EnvInfo, count: int, split: str = "all") -> list[str]:
    """`<split>/<index>` ids; with split 'all', splits take turns so every split is covered."""
    available = available_episodes(info, split)
    if not 1 <= count <= available:
        where = "in all splits" if split == "all" else f"in split {split!r}"
        raise ConfigError(f"{info.env_id} has {available} episodes {where}; got --episodes {count}")
    if split == "all":
        splits = info.splits
        return [f"{splits[i % len(splits)]}/{i // len(splits)}" for i in range(count)]
    return [f"{split}/{i}" for i in range(count)]


def check_episode_id(info: EnvInfo, episode_id: str) -> str:
    """`episode_id` if the env has it; a ConfigError naming the valid range otherwise."""
    try:
        _, index = parse_episode_id(episode_id, info.splits)
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc
    if index >= info.episodes_per_split:
        raise ConfigError(
            f"{info.env_id} has episodes 0..{info.episodes_per_split - 1} per split; "
            f"got {episode_id!r}"
        )
    return episode_id
