"""EmbodiedBench plan models and the JSON Schemas sent to (or enforced on) the model.

Two schemas:
* `embodied_planning_schema` is EmbodiedBench's generic `embodied_planning` schema exactly as the
  harness sends it (`planner/planner_config/generation_guide.py`, kept as data in
  `prompts/eb/generation_guide.json`).
* `constrained_plan_schema` is per episode: every plan item is one of the valid
  `{action_id: const i, action_name: const name_i}` pairs, so id and name cannot disagree and an
  out-of-range id cannot be decoded. Ranges are const pairs, never `minimum`/`maximum`, which some
  grammar engines silently ignore.
"""

from __future__ import annotations

import copy
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from agent_runtime.actions import ActionSpace
from agent_runtime.resources import read_json

# EmbodiedBench's plan-length guideline ("Each plan should include no more than 20 actions").
MAX_PLAN_ITEMS = 20
SCHEMA_NAME = "embodied_planning"


class PlanItem(BaseModel):
    model_config = ConfigDict(extra="ignore")
    action_id: int
    action_name: str


class LanguagePlan(BaseModel):
    """The language-only plan (`llm_generation_guide`); field order is the harness's."""

    model_config = ConfigDict(extra="ignore")
    reasoning_and_reflection: str = ""
    language_plan: str = ""
    executable_plan: list[PlanItem] = Field(default_factory=list)


class VisionPlan(BaseModel):
    """The vision plan (`vlm_generation_guide`); field order is the harness's."""

    model_config = ConfigDict(extra="ignore")
    visual_state_description: str = ""
    reasoning_and_reflection: str = ""
    language_plan: str = ""
    executable_plan: list[PlanItem] = Field(default_factory=list)


def embodied_planning_schema(language_only: bool = False) -> dict[str, Any]:
    """EmbodiedBench's generic schema (a fresh copy; callers may mutate it)."""
    guide = read_json("prompts", "eb/generation_guide.json")
    return copy.deepcopy(guide["language" if language_only else "vision"])


def constrained_plan_schema(
    actions: ActionSpace,
    language_only: bool = False,
    max_items: int = MAX_PLAN_ITEMS,
    max_text_length: int | None = None,
    min_items: int = 1,
) -> dict[str, Any]:
    """Per-episode schema whose plan items can only be valid (id, name) pairs."""
    text: dict[str, Any] = {"type": "string"}
    if max_text_length is not None:
        text["maxLength"] = max_text_length
    fields = ["reasoning_and_reflection", "language_plan"]
    if not language_only:
        fields.insert(0, "visual_state_description")
    pairs = [
        {
            "type": "object",
            "properties": {"action_id": {"const": i}, "action_name": {"const": name}},
            "required": ["action_id", "action_name"],
            "additionalProperties": False,
        }
        for i, name in enumerate(actions)
    ]
    properties: dict[str, Any] = {f: dict(text) for f in fields}
    properties["executable_plan"] = {
        "type": "array",
        "items": {"anyOf": pairs},
        "minItems": min_items,
        "maxItems": max_items,
    }
    return {
        "type": "object",
        "properties": properties,
        "required": [*fields, "executable_plan"],
        "additionalProperties": False,
    }


def response_format(schema: dict[str, Any], name: str = SCHEMA_NAME) -> dict[str, Any]:
    """The OpenAI `response_format` wrapper EmbodiedBench uses."""
    return {"type": "json_schema", "json_schema": {"name": name, "schema": schema}}
