"""Model text -> EmbodiedBench plan, or a typed parse error. Nothing escapes as an exception.

Strict EmbodiedBench semantics (`planner/vlm_planner.py::json_to_action`, ENV_REFERENCE §1.3):
an empty plan ends the episode; an unusable first id makes the whole output invalid; a later
unusable id truncates the plan to its valid prefix; only ids are executed.

On top of that, repairs (on by default, each reported in the diagnostics): code fences, prose
around the JSON, trailing commas, single-quoted python-dict output, `action_description` in place
of `action_name`, and numeric strings or integral floats as ids. Booleans are never ids.
"""

from __future__ import annotations

import ast
import json
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any, Literal

from agent_runtime.actions import ActionSpace
from agent_runtime.errors import EmptyPlan, InvalidAction, MalformedOutput, PlanParseError

NamePolicy = Literal["trust-id", "trust-name", "reject"]
NAME_POLICIES: tuple[str, ...] = ("trust-id", "trust-name", "reject")
TEXT_FIELDS = ("visual_state_description", "reasoning_and_reflection", "language_plan")

_FENCE = re.compile(r"```[ \t]*(?:json|JSON|python)?[ \t]*\n?(.*?)```", re.DOTALL)


@dataclass
class ParseDiagnostics:
    repairs: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    truncated_at: int | None = None


@dataclass
class ParsedPlan:
    action_ids: list[int]
    action_names: list[str]
    fields: dict[str, str] = field(default_factory=dict)


@dataclass
class ParseResult:
    plan: ParsedPlan | None
    error: PlanParseError | None
    diagnostics: ParseDiagnostics

    @property
    def ok(self) -> bool:
        return self.plan is not None

    @property
    def empty(self) -> bool:
        return isinstance(self.error, EmptyPlan)


@dataclass(frozen=True)
class _Rejected:
    reason: str


def _unquoted(text: str, quotes: str, start: int = 0) -> Iterator[tuple[int, str]]:
    """(index, char) of every character outside the strings quoted with `quotes`."""
    quote: str | None = None
    escaped = False
    for i in range(start, len(text)):
        ch = text[i]
        if quote:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == quote:
                quote = None
        elif ch in quotes:
            quote = ch
        else:
            yield i, ch


def _outermost_object(text: str) -> str | None:
    """The first balanced {...} span, aware of single- and double-quoted strings."""
    start = text.find("{")
    if start < 0:
        return None
    depth = 0
    for i, ch in _unquoted(text, "\"'", start):
        if ch == "{":
            depth += 1
        elif ch == "}":
            depth -= 1
            if depth == 0:
                return text[start : i + 1]
    return None


def _drop_trailing_commas(text: str) -> str:
    drop = {
        i
        for i, ch in _unquoted(text, '"')
        if ch == "," and text[i + 1 :].lstrip()[:1] in ("}", "]")
    }
    return "".join(ch for i, ch in enumerate(text) if i not in drop)


def _try_json(text: str) -> Any:
    try:
        return json.loads(text)
    except (ValueError, RecursionError):
        return _Rejected("not JSON")


def _try_python_literal(text: str) -> Any:
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
        return _Rejected("not a python literal")


def load_plan_object(text: str, repair: bool, diagnostics: ParseDiagnostics) -> Any:
    """Decode the model text into a python object, recording each repair used."""
    obj = _try_json(text)
    if not isinstance(obj, _Rejected) or not repair:
        return obj
    candidate = text
    fence = _FENCE.search(candidate)
    if fence:
        candidate = fence.group(1)
        diagnostics.repairs.append("code_fence")
        obj = _try_json(candidate)
        if not isinstance(obj, _Rejected):
            return obj
    span = _outermost_object(candidate)
    if span is not None and span != candidate.strip():
        candidate = span
        diagnostics.repairs.append("surrounding_text")
        obj = _try_json(candidate)
        if not isinstance(obj, _Rejected):
            return obj
    decommaed = _drop_trailing_commas(candidate)
    if decommaed != candidate:
        obj = _try_json(decommaed)
        if not isinstance(obj, _Rejected):
            diagnostics.repairs.append("trailing_comma")
            return obj
    obj = _try_python_literal(candidate)
    if not isinstance(obj, _Rejected):
        diagnostics.repairs.append("python_literal")
    return obj


def _coerce_id(value: Any, repair: bool, diagnostics: ParseDiagnostics) -> int | _Rejected:
    if isinstance(value, bool):
        return _Rejected(f"boolean {value!r} is not an action id")
    if isinstance(value, int):
        return value
    if not repair:
        return _Rejected(f"action id {value!r} is not an integer")
    if isinstance(value, float):
        if value.is_integer():
            diagnostics.repairs.append("float_id")
            return int(value)
        return _Rejected(f"action id {value!r} is not integral")
    if isinstance(value, str):
        s = value.strip()
        if re.fullmatch(r"[+-]?\d+", s):
            diagnostics.repairs.append("string_id")
            return int(s)
        if re.fullmatch(r"[+-]?\d+\.0*", s):
            diagnostics.repairs.append("string_id")
            return int(float(s))
    return _Rejected(f"action id {value!r} is not an integer")


def _resolve_item(
    item: dict[str, Any],
    actions: ActionSpace,
    policy: NamePolicy,
    repair: bool,
    diagnostics: ParseDiagnostics,
) -> int | _Rejected:
    raw_id = _coerce_id(item["action_id"], repair, diagnostics)
    name = item.get("action_name")
    if name is None and repair and "action_description" in item:
        name = item["action_description"]
        diagnostics.repairs.append("action_description")
    named_id = actions.id_of(name) if isinstance(name, str) else None
    if policy == "trust-name" and named_id is not None:
        if raw_id != named_id:
            diagnostics.errors.append(f"id {item['action_id']!r} replaced by name {name!r}")
        return named_id
    if isinstance(raw_id, _Rejected):
        return raw_id
    if raw_id not in actions:
        return _Rejected(f"action id {raw_id} is outside 0..{actions.max_id}")
    if isinstance(name, str) and name != actions[raw_id]:
        if policy == "reject":
            return _Rejected(f"action id {raw_id} is {actions[raw_id]!r}, not {name!r}")
        diagnostics.errors.append(f"name mismatch at id {raw_id}: {name!r}")
    return raw_id


def parse_plan(
    text: str,
    actions: ActionSpace,
    name_policy: NamePolicy = "trust-id",
    repair: bool = True,
) -> ParseResult:
    """Parse one model output. Always returns; the error, if any, is in the result."""
    diagnostics = ParseDiagnostics()
    try:
        return _parse(text, actions, name_policy, repair, diagnostics)
    except Exception as exc:  # a parser bug must still not crash an episode
        err = MalformedOutput(f"parser failure: {type(exc).__name__}: {exc}", text)
        diagnostics.errors.append(err.message)
        return ParseResult(None, err, diagnostics)


def _fail(error: PlanParseError, diagnostics: ParseDiagnostics) -> ParseResult:
    diagnostics.errors.append(error.message)
    return ParseResult(None, error, diagnostics)


def _parse(
    text: str,
    actions: ActionSpace,
    policy: NamePolicy,
    repair: bool,
    diagnostics: ParseDiagnostics,
) -> ParseResult:
    if not isinstance(text, str):
        return _fail(
            MalformedOutput(f"model output is {type(text).__name__}, not text"), diagnostics
        )
    obj = load_plan_object(text, repair, diagnostics)
    if isinstance(obj, _Rejected):
        return _fail(MalformedOutput("output is not a JSON object", text), diagnostics)
    if not isinstance(obj, dict):
        return _fail(
            MalformedOutput(f"output is a JSON {type(obj).__name__}, not an object", text),
            diagnostics,
        )
    plan = obj.get("executable_plan")
    if not isinstance(plan, list):
        return _fail(
            MalformedOutput("'executable_plan' is missing or not a list", text), diagnostics
        )
    if not plan:
        return _fail(EmptyPlan("'executable_plan' is empty", text), diagnostics)
    for i, item in enumerate(plan):
        if not isinstance(item, dict) or "action_id" not in item:
            # EmbodiedBench reads x['action_id'] for every item; any miss invalidates the output.
            return _fail(MalformedOutput(f"plan item {i} has no 'action_id'", text), diagnostics)
    ids: list[int] = []
    for i, item in enumerate(plan):
        resolved = _resolve_item(item, actions, policy, repair, diagnostics)
        if isinstance(resolved, _Rejected):
            if i == 0:
                return _fail(InvalidAction(resolved.reason, text), diagnostics)
            diagnostics.truncated_at = i
            diagnostics.errors.append(f"plan truncated at item {i}: {resolved.reason}")
            break
        ids.append(resolved)
    fields = {f: obj[f] for f in TEXT_FIELDS if isinstance(obj.get(f), str)}
    return ParseResult(ParsedPlan(ids, [actions[i] for i in ids], fields), None, diagnostics)
