"""Loading of package data (prompt templates, examples) through importlib.resources."""

from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources
from typing import Any

from agent_runtime.errors import PromptTemplateError


@lru_cache(maxsize=64)
def read_text(package: str, path: str) -> str:
    """The text of `path` inside `package`, e.g. ('prompts', 'eb_habitat/system_prompt.txt')."""
    try:
        return resources.files(package).joinpath(path).read_text(encoding="utf-8")
    except (FileNotFoundError, ModuleNotFoundError) as exc:
        raise PromptTemplateError(f"package data {package}/{path} is missing") from exc


def read_json(package: str, path: str) -> Any:
    return json.loads(read_text(package, path))
