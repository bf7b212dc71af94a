"""Failure taxonomy (INFUSER appendix C, Table 8): failed actions -> error category and subtype.

The rules are data (`agent_runtime/taxonomy_rules/<family>.json`), tried in order per
benchmark; every figure is computed from step records, so old runs can be re-classified.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

from agent_runtime.errors import ConfigError, PromptTemplateError
from agent_runtime.resources import read_json

PLANNING = ("missing_prerequisite", "wrong_action_sequence", "spatial_navigation")
REASONING = (
    "object_confusion",
    "state_tracking",
    "container_mismatch",
    "manipulation",
    "termination",
)
SUBTYPE_LABELS = {
    "missing_prerequisite": "Missing Prerequisites",
    "wrong_action_sequence": "Wrong Action Sequence",
    "spatial_navigation": "Navigation Errors",
    "object_confusion": "Object Confusion",
    "state_tracking": "State Tracking",
    "container_mismatch": "Container Mismatch",
    "manipulation": "Manipulation Errors",
    "termination": "Termination Errors",
    "unclassified": "Unclassified",
}


@dataclass(frozen=True)
class Rule:
    id: str
    category: str
    subtype: str
    kinds: tuple[str, ...] = ()
    feedback: re.Pattern[str] | None = None
    context: Mapping[str, Any] = field(default_factory=dict)
    previous_kind: tuple[str | None, ...] | None = None
    previous_kind_not: tuple[str | None, ...] | None = None
    description: str = ""

    def matches(
        self, kind: str | None, feedback: str, context: Mapping[str, Any], previous: str | None
    ) -> bool:
        if self.kinds and kind not in self.kinds:
            return False
        if self.feedback is not None and not self.feedback.search(feedback):
            return False
        for key, want in self.context.items():
            if key not in context or context[key] != want:
                return False
        if self.previous_kind is not None and previous not in self.previous_kind:
            return False
        return not (self.previous_kind_not is not None and previous in self.previous_kind_not)


@dataclass(frozen=True)
class RuleSet:
    family: str
    action_kinds: Mapping[str, re.Pattern[str]]
    rules: tuple[Rule, ...]

    def kind_of(self, action_name: str | None) -> str | None:
        if action_name is None:
            return None
        for kind, pattern in self.action_kinds.items():
            if pattern.search(action_name):
                return kind
        return None

    def classify(
        self,
        action_name: str,
        feedback: str,
        context: Mapping[str, Any] | None = None,
        previous_action: str | None = None,
    ) -> Rule | None:
        kind, previous = self.kind_of(action_name), self.kind_of(previous_action)
        for rule in self.rules:
            if rule.matches(kind, feedback, context or {}, previous):
                return rule
        return None


def _as_tuple(value: Any) -> tuple[Any, ...]:
    return tuple(value) if isinstance(value, list) else (value,)


@lru_cache(maxsize=16)
def load_rules(family: str) -> RuleSet:
    """The family's rules (`taxonomy_rules/<family>.json`). A family without a rules file (a
    benchmark added without one) gets none: its failures all count as unclassified, and the run
    still ends with its report."""
    try:
        raw = read_json("agent_runtime", f"taxonomy_rules/{family}.json")
    except PromptTemplateError:
        return RuleSet(family, {}, ())
    except ValueError as exc:
        raise ConfigError(
            f"failure taxonomy rules for {family!r} are not valid JSON: {exc}"
        ) from exc
    rules = []
    for r in raw["rules"]:
        if r["subtype"] not in (*PLANNING, *REASONING, "unclassified"):
            raise ConfigError(f"rule {r['id']}: unknown subtype {r['subtype']!r}")
        rules.append(
            Rule(
                id=r["id"],
                category=r["category"],
                subtype=r["subtype"],
                kinds=_as_tuple(r["kind"]) if "kind" in r else (),
                feedback=re.compile(r["feedback"]) if r.get("feedback") else None,
                context=dict(r.get("context", {})),
                previous_kind=_as_tuple(r["previous_kind"]) if "previous_kind" in r else None,
                previous_kind_not=_as_tuple(r["previous_kind_not"])
                if "previous_kind_not" in r
                else None,
                description=r.get("description", ""),
            )
        )
    kinds = {k: re.compile(v) for k, v in raw["action_kinds"].items()}
    return RuleSet(family, kinds, tuple(rules))


def failure_taxonomy(steps: Iterable[Mapping[str, Any]], rules: RuleSet) -> dict[str, Any]:
    """Counts per category and subtype over the failed actions in `steps` (step-record dicts).

    Steps must be in episode order; an empty plan in an unfinished episode counts as a
    termination error (the model declared the task done).
    """
    subtypes = dict.fromkeys((*PLANNING, *REASONING, "unclassified"), 0)
    by_rule: dict[str, int] = {}
    previous: dict[str, str | None] = {}
    failures = 0
    for step in steps:
        episode = str(step.get("episode_id"))
        if step.get("status") == "empty_plan":
            subtypes["termination"] += 1
            continue
        if step.get("env_step") is None:
            continue
        action = step.get("action_name")
        if step.get("success") is False:
            failures += 1
            rule = rules.classify(
                str(action),
                str(step.get("feedback") or ""),
                step.get("failure_context") or {},
                previous.get(episode),
            )
            key = rule.subtype if rule else "unclassified"
            subtypes[key] += 1
            by_rule[rule.id if rule else "unclassified"] = (
                by_rule.get(rule.id if rule else "unclassified", 0) + 1
            )
        previous[episode] = action
    return {
        "total_failures": failures,
        "planning_errors": sum(subtypes[s] for s in PLANNING),
        "reasoning_errors": sum(subtypes[s] for s in REASONING),
        "subtypes": subtypes,
        "rules": dict(sorted(by_rule.items())),
    }
