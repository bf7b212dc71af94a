"""One decision: render the prompt, ask the policy, parse the plan. Shared by the episode loop
and the policy server, so both send byte-identical prompts and apply the same parser."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from agent_runtime.actions import ActionSpace
from agent_runtime.formats.eb.harness_models import harness_profile, rewrite_reply
from agent_runtime.formats.eb.parsing import NamePolicy, ParseResult, parse_plan
from agent_runtime.formats.eb.prompting import (
    ChatTurn,
    EBPromptBuilder,
    HistoryEntry,
    prompt_sha256,
)
from agent_runtime.formats.eb.schemas import (
    MAX_PLAN_ITEMS,
    constrained_plan_schema,
    embodied_planning_schema,
)
from agent_runtime.policies.base import Generation, GenerationRequest, Policy, PolicyContext
from agent_runtime.records import StepRecord, StepStatus, UsageRecord


@dataclass(frozen=True)
class DecisionSettings:
    name_policy: NamePolicy = "trust-id"
    repair: bool = False  # False: parse exactly as EmbodiedBench does (the default)
    temperature: float = 0.0
    max_tokens: int = 2048
    top_p: float = 1.0
    # The model name the harness believes it talks to (its reply rewrite, harness_models.py).
    harness_model: str | None = None


@dataclass(frozen=True)
class Prompt:
    messages: list[dict[str, Any]]
    text: str  # the text of the last user turn (what `agent-prompt` prints)
    sha256: str
    render_s: float


def response_schema(
    mode: str,
    actions: ActionSpace,
    language_only: bool,
    max_text_length: int | None = None,
    max_items: int = MAX_PLAN_ITEMS,
) -> dict[str, Any] | None:
    """The schema sent with each request: 'generic' (the harness's), 'constrained' or 'none'."""
    if mode == "none":
        return None
    if mode == "constrained":
        return constrained_plan_schema(
            actions, language_only, max_items=max_items, max_text_length=max_text_length
        )
    return embodied_planning_schema(language_only)


def render(
    builder: EBPromptBuilder,
    instruction: str,
    actions: ActionSpace,
    history: Sequence[HistoryEntry],
    image_url: str | None = None,
    turns: Sequence[ChatTurn] = (),
    observation_text: str | None = None,
) -> Prompt:
    start = time.perf_counter()
    messages, text = builder.messages(
        instruction, actions, history, image_url, turns, observation_text
    )
    return Prompt(messages, text, prompt_sha256(text), time.perf_counter() - start)


@dataclass
class Decision:
    prompt: Prompt
    generation: Generation
    parsed: ParseResult
    model_s: float
    runtime_s: float  # prompt rendering + parsing: the runtime's own share of the call
    planner_step: int = 0
    # The output runs no action under the harness's parser but does under the repairing one
    # (whichever of the two this run uses): what `--repair` rescues.
    repair_rescue: bool = False

    def record(self, first: bool, status: StepStatus, **fields: Any) -> StepRecord:
        """A step record of this call; the model text and diagnostics go on the first only."""
        usage = self.generation.usage
        head: dict[str, Any] = {}
        if first:
            diag = self.parsed.diagnostics
            head = {
                "model_text": self.generation.text,
                "repairs": list(diag.repairs),
                "parse_notes": list(diag.errors),
                "repair_rescue": self.repair_rescue,
                "finish_reason": self.generation.finish_reason,
                "usage": UsageRecord(**dataclasses.asdict(usage)) if usage else None,
            }
        # The injection replaced one action of the plan: it goes on that action's step only, so
        # a step marked injected is the step that ran the replacement.
        injected = self.generation.metadata.get("injected")
        if injected and fields.get("plan_index") != injected.get("index"):
            injected = None
        return StepRecord(
            planner_step=self.planner_step,
            prompt_sha256=self.prompt.sha256,
            status=status,
            injected=injected,
            **head,
            **fields,
        )


async def decide(
    policy: Policy,
    prompt: Prompt,
    schema: dict[str, Any] | None,
    context: PolicyContext,
    settings: DecisionSettings,
) -> Decision:
    """Ask the policy and parse its answer. Policy failures (AgentRuntimeError) propagate."""
    request = GenerationRequest(
        prompt.messages,
        schema,
        temperature=settings.temperature,
        max_tokens=settings.max_tokens,
        context=context,
        top_p=settings.top_p,
    )
    start = time.perf_counter()
    generation = await policy.generate(request)
    model_s = time.perf_counter() - start
    parse_start = time.perf_counter()
    parsed, rescue = parse_reply(generation.text, context.actions, settings)
    runtime_s = prompt.render_s + time.perf_counter() - parse_start
    return Decision(prompt, generation, parsed, model_s, runtime_s, context.planner_step, rescue)


def parse_reply(
    text: str, actions: ActionSpace, settings: DecisionSettings
) -> tuple[ParseResult, bool]:
    """Parse a reply as the run is configured, and say whether a repair rescues it.

    The reply first goes through the rewrite EmbodiedBench's client applies for the model name
    (harness_models.py). The other parser runs only where the answer can differ: on an output
    the harness's parser cannot run (strict mode), or on a runnable one (repair mode)."""
    note = None
    if harness_profile(settings.harness_model).rewrite_reply:
        rewritten = rewrite_reply(text)
        if rewritten != text:
            note = f"reply rewritten as EmbodiedBench's client does for {settings.harness_model}"
        text = rewritten
    parsed = parse_plan(text, actions, settings.name_policy, settings.repair)
    if settings.repair:
        rescue = parsed.usable and not parse_plan(text, actions, settings.name_policy).usable
    else:
        rescue = not parsed.usable and parse_plan(text, actions, settings.name_policy, True).usable
    if note:
        parsed.diagnostics.errors.insert(0, note)
    return parsed, rescue
