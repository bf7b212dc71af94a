"""The training data: a LLaMA-Factory dataset folder (what `agent-synth` writes under
`<out>/llamafactory/`) read into prompt/completion chats, and the hashes of its files.

No training library is needed here. The sharegpt layout is LLaMA-Factory's
(`data/README.md` of hiyouga/LLaMA-Factory): `dataset_info.json` maps a dataset name to its
`file_name`, `formatting: sharegpt`, the `columns` (`messages`, `system`, `images`) and the
`tags` (`role_tag`, `content_tag`, `user_tag`, `assistant_tag`, `system_tag`), with
LLaMA-Factory's defaults (`conversations`, `from`/`value`, `human`/`gpt`) when a key is absent.
"""

from __future__ import annotations

import hashlib
import json
import random
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agent_runtime.errors import ConfigError

INFO_FILE = "dataset_info.json"
# LLaMA-Factory's defaults for a sharegpt dataset (its DatasetAttr).
_DEFAULT_COLUMNS = {"messages": "conversations", "system": None, "images": None}
_DEFAULT_TAGS = {
    "role_tag": "from",
    "content_tag": "value",
    "user_tag": "human",
    "assistant_tag": "gpt",
    "system_tag": "system",
}


@dataclass(frozen=True)
class Chat:
    """One training example: the chat before the reply, and the reply (the only tokens the
    loss is taken on)."""

    dataset: str
    index: int
    prompt: list[dict[str, str]]
    completion: str


@dataclass(frozen=True)
class Dataset:
    folder: Path
    names: list[str]
    files: dict[str, Path]  # dataset_info.json and each data file, by name relative to folder
    chats: list[Chat]


def locate(data: Path) -> Path:
    """The folder holding dataset_info.json: `data` itself, its llamafactory/ (agent-synth's
    output folder) or the folder of a dataset_info.json path."""
    if data.is_file() and data.name == INFO_FILE:
        return data.parent
    for folder in (data, data / "llamafactory"):
        if (folder / INFO_FILE).is_file():
            return folder
    raise ConfigError(
        f"--data {data}: no {INFO_FILE} there or in {data / 'llamafactory'} "
        "(give agent-synth's --out folder)"
    )


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def file_hashes(dataset: Dataset) -> dict[str, str]:
    return {name: sha256_file(path) for name, path in sorted(dataset.files.items())}


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ConfigError(f"cannot read {path}: {exc}") from exc


def load(data: Path, names: list[str] | None = None) -> Dataset:
    folder = locate(data)
    info = _read_json(folder / INFO_FILE)
    if not isinstance(info, dict) or not info:
        raise ConfigError(f"{folder / INFO_FILE} must map dataset names to their descriptions")
    chosen = list(dict.fromkeys(names)) if names else list(info)
    unknown = [n for n in chosen if n not in info]
    if unknown:
        raise ConfigError(
            f"--dataset {', '.join(unknown)} not in {folder / INFO_FILE}; it has: {', '.join(info)}"
        )
    files = {INFO_FILE: folder / INFO_FILE}
    chats: list[Chat] = []
    for name in chosen:
        spec = info[name]
        if not isinstance(spec, dict) or not isinstance(spec.get("file_name"), str):
            raise ConfigError(f"dataset {name!r} in {folder / INFO_FILE} has no file_name")
        if spec.get("formatting", "alpaca") != "sharegpt":
            raise ConfigError(
                f"dataset {name!r}: formatting {spec.get('formatting', 'alpaca')!r}; agent-train "
                "reads sharegpt (what agent-synth writes)"
            )
        path = folder / spec["file_name"]
        if not path.is_file():
            raise ConfigError(f"dataset {name!r}: {path} does not exist")
        files[spec["file_name"]] = path
        rows = _read_json(path)
        if not isinstance(rows, list):
            raise ConfigError(f"{path} must hold a JSON list of examples")
        columns = {**_DEFAULT_COLUMNS, **(spec.get("columns") or {})}
        tags = {**_DEFAULT_TAGS, **(spec.get("tags") or {})}
        chats.extend(_chat(name, i, row, columns, tags, path) for i, row in enumerate(rows))
    if not chats:
        raise ConfigError(f"{folder}: the datasets hold no examples")
    return Dataset(folder, chosen, files, chats)


def _chat(
    name: str,
    index: int,
    row: Any,
    columns: dict[str, Any],
    tags: dict[str, Any],
    path: Path,
) -> Chat:
    where = f"{path.name} example {index}"
    if not isinstance(row, dict):
        raise ConfigError(f"{where}: not an object")
    images = row.get(columns["images"]) if columns.get("images") else None
    if images:
        raise ConfigError(
            f"{where} has images; agent-train trains text-only examples (the symbolic "
            "simulators' data)"
        )
    turns = row.get(columns["messages"])
    if not isinstance(turns, list) or not turns:
        raise ConfigError(f"{where}: no {columns['messages']!r} list")
    roles = {
        tags["user_tag"]: "user",
        tags["assistant_tag"]: "assistant",
        tags["system_tag"]: "system",
    }
    messages: list[dict[str, str]] = []
    system = row.get(columns["system"]) if columns.get("system") else None
    if isinstance(system, str) and system:
        messages.append({"role": "system", "content": system})
    for k, turn in enumerate(turns):
        role = roles.get(turn.get(tags["role_tag"])) if isinstance(turn, dict) else None
        content = turn.get(tags["content_tag"]) if isinstance(turn, dict) else None
        if role is None or not isinstance(content, str):
            raise ConfigError(
                f"{where}, turn {k}: expected {tags['role_tag']!r} one of {sorted(roles)} and a "
                f"string {tags['content_tag']!r}"
            )
        if role == "system" and k:
            raise ConfigError(f"{where}, turn {k}: a system turn after the first")
        messages.append({"role": role, "content": content})
    if messages[-1]["role"] != "assistant" or len(messages) < 2:
        raise ConfigError(f"{where}: the last turn must be the assistant's reply")
    return Chat(name, index, messages[:-1], messages[-1]["content"])


def compact_json(text: str) -> str:
    """A reply that is a JSON object, without the whitespace between tokens (what the vllm
    policy's constrained decoding emits); anything else unchanged."""
    try:
        value = json.loads(text)
    except ValueError:
        return text
    if not isinstance(value, dict):
        return text
    return json.dumps(value, ensure_ascii=False, separators=(",", ":"))


def select(chats: list[Chat], max_examples: int | None, seed: int) -> list[Chat]:
    """`max_examples` of `chats` drawn without replacement (seeded), in their dataset order."""
    if max_examples is None or max_examples >= len(chats):
        return list(chats)
    keep = sorted(random.Random(seed).sample(range(len(chats)), max_examples))
    return [chats[i] for i in keep]
