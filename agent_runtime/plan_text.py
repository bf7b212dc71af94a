"""A plan as the JSON text a VLM would emit, so scripted policies go through the parser."""

from __future__ import annotations

import json
from collections.abc import Sequence

from agent_runtime.actions import ActionSpace


def plan_text(
    action_ids: Sequence[int],
    actions: ActionSpace,
    *,
    language_only: bool,
    reasoning: str = "",
    language_plan: str | None = None,
    visual_state: str = "",
) -> str:
    steps = [{"action_id": int(i), "action_name": actions[int(i)]} for i in action_ids]
    if language_plan is None:
        language_plan = " ".join(f"{k + 1}. {s['action_name']}." for k, s in enumerate(steps))
    obj: dict[str, object] = {}
    if not language_only:
        obj["visual_state_description"] = visual_state
    obj["reasoning_and_reflection"] = reasoning
    obj["language_plan"] = language_plan
    obj["executable_plan"] = steps
    return json.dumps(obj, ensure_ascii=False)
