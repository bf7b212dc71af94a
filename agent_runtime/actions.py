"""Ordered action lists with id <-> name lookup, and the EmbodiedBench list rendering."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

from agent_runtime.errors import ConfigError


@dataclass(frozen=True)
class ActionSpace:
    """An ordered, duplicate-free list of action names; the index is the action id."""

    names: tuple[str, ...]
    _index: dict[str, int] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        index: dict[str, int] = {}
        for i, name in enumerate(self.names):
            if name in index:
                raise ConfigError(f"duplicate action name {name!r} at ids {index[name]} and {i}")
            index[name] = i
        object.__setattr__(self, "_index", index)

    @classmethod
    def of(cls, names: Sequence[str]) -> ActionSpace:
        return cls(tuple(names))

    def __len__(self) -> int:
        return len(self.names)

    def __iter__(self) -> Iterator[str]:
        return iter(self.names)

    def __getitem__(self, action_id: int) -> str:
        return self.names[action_id]

    def __contains__(self, action_id: object) -> bool:
        return (
            isinstance(action_id, int)
            and not isinstance(action_id, bool)
            and 0 <= action_id < len(self.names)
        )

    def name(self, action_id: int) -> str:
        if action_id not in self:
            raise ConfigError(f"action id {action_id!r} is outside 0..{len(self.names) - 1}")
        return self.names[action_id]

    def id_of(self, name: str) -> int | None:
        """The id of `name`, or None when no action has that exact name."""
        return self._index.get(name)

    @property
    def max_id(self) -> int:
        return len(self.names) - 1

    def eb_listing(self) -> str:
        """The action list exactly as EmbodiedBench's planner concatenates it.

        Source: EmbodiedBench `planner/vlm_planner.py` (ENV_REFERENCE §1.2, `ACTS`):
        '\\naction id i: name' per action, joined by ', '.
        """
        return ", ".join(f"\naction id {i}: {name}" for i, name in enumerate(self.names))
