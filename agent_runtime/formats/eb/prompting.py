"""EmbodiedBench prompt assembly (first call, replanning, chat-history mode) from `prompts/`.

Every string comes from the data files under `prompts/`; this module only assembles them in the
order EmbodiedBench's `planner/vlm_planner.py::process_prompt` does (ENV_REFERENCE §1.2).
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

from agent_runtime.actions import ActionSpace
from agent_runtime.errors import ConfigError, PromptTemplateError
from agent_runtime.formats.base import HistoryEntry as HistoryEntry
from agent_runtime.formats.eb.harness_models import format_template, harness_profile, relabel_image
from agent_runtime.resources import read_json, read_text

PromptVariant = Literal["eb", "infuser"]
ImagePosition = Literal["before", "after"]


# Prompt families by benchmark: where the system prompts and in-context examples live.
def prompt_family(name: str) -> dict[str, str]:
    """The files of an EmbodiedBench prompt family (`prompts/<name>/family.json`): the system
    prompt of each variant, the in-context examples, and per-split examples where a split has
    its own. A new family is a folder of data; no code names it."""
    try:
        manifest: dict[str, str] = read_json("agent_runtime.prompts", f"{name}/family.json")
    except PromptTemplateError as exc:
        raise ConfigError(
            f"no EmbodiedBench prompt family {name!r} (prompts/{name}/family.json)"
        ) from exc
    return {k: v for k, v in manifest.items() if not k.startswith("_")}


@dataclass(frozen=True)
class PromptOptions:
    variant: PromptVariant = "eb"
    n_shot: int = 10
    language_only: bool = False
    chat_history: bool = False
    env_feedback: bool = True
    image_position: ImagePosition = "before"
    # Appended after the EB text when set; off by default so prompts stay byte-exact.
    include_observation_text: bool = False
    # The model name the harness believes it talks to: EmbodiedBench appends an output-format
    # template and relabels images for some names (agent_runtime/formats/eb/harness_models.py).
    harness_model: str | None = None

    def __post_init__(self) -> None:
        if self.variant not in ("eb", "infuser"):
            raise ConfigError(f"prompt variant must be 'eb' or 'infuser', got {self.variant!r}")
        if self.image_position not in ("before", "after"):
            raise ConfigError(
                f"image_position must be 'before' or 'after', got {self.image_position!r}"
            )
        if self.n_shot < 0:
            raise ConfigError(f"n_shot must be >= 0, got {self.n_shot}")


@dataclass
class ChatTurn:
    """A finished user/assistant exchange, kept for `chat_history` mode."""

    user_text: str
    image_url: str | None
    assistant_text: str


def _fill(template: str, **slots: Any) -> str:
    try:
        return template.format(**slots)
    except (KeyError, IndexError) as exc:
        raise PromptTemplateError(f"template slot {exc} was not provided") from exc


def prompt_sha256(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


@dataclass
class EBPromptBuilder:
    """Renders EmbodiedBench prompts for one benchmark family and one set of options."""

    family: str = "eb_habitat"
    options: PromptOptions = field(default_factory=PromptOptions)
    split: str | None = None  # some families use per-split in-context examples

    def __post_init__(self) -> None:
        files = prompt_family(self.family)
        self._system = read_text("agent_runtime.prompts", files[self.options.variant])
        examples = files.get(f"examples:{self.split}", files["examples"])
        self._examples: list[str] = list(read_json("agent_runtime.prompts", examples))
        strings: dict[str, Any] = dict(read_json("agent_runtime.prompts", "eb/assembly.json"))
        if self.options.variant == "infuser":
            strings.update(read_json("agent_runtime.prompts", "eb/infuser_overrides.json"))
        self._s: dict[str, Any] = strings

    # -- pieces -----------------------------------------------------------------------------
    def _examples_block(self, replan: bool) -> str:
        header = self._s["example_replan" if replan else "example_first"]
        shots = self._examples[: self.options.n_shot]
        separator: str = self._s["example_separator"]
        return separator.join(_fill(header, index=i, example=x) for i, x in enumerate(shots))

    def _system_prompt(self, actions: ActionSpace, replan: bool) -> str:
        listing = actions.eb_listing()
        if self._s.get("action_list_strip_leading_newline"):
            listing = listing.removeprefix("\n")
        return _fill(
            self._system,
            max_action_id=actions.max_id,
            action_list=listing,
            examples=self._examples_block(replan),
        )

    def _history_block(self, actions: ActionSpace, history: Sequence[HistoryEntry]) -> str:
        key = "history_step_feedback" if self.options.env_feedback else "history_step"
        steps = "".join(
            _fill(
                self._s[key],
                step=k,
                action_id=h.action_id,
                action_name=actions[h.action_id],
                feedback=h.feedback,
            )
            for k, h in enumerate(history)
        )
        return str(self._s["history_header"]) + steps

    def _replan_closing(self, instruction: str, actions: ActionSpace) -> str:
        mode = "language" if self.options.language_only else "vision"
        key = f"replan_closing_{mode}"
        if self.options.chat_history and self.options.language_only:
            key = "chat_replan_closing_language"
        closing = _fill(self._s[key], instruction=instruction, max_action_id=actions.max_id)
        if not self.options.env_feedback:
            closing = closing.replace(self._s["no_feedback_omits"], "")
        return closing

    # -- public -----------------------------------------------------------------------------
    def render_text(
        self,
        instruction: str,
        actions: ActionSpace,
        history: Sequence[HistoryEntry] = (),
    ) -> str:
        """The prompt text of one call, as `VLMPlanner.process_prompt` chooses it
        (PL/vlm_planner.py:53-92): the first-call prompt while nothing has been executed (in
        `chat_history` mode too, so a turn after an unusable reply repeats it), then the
        replanning prompt, or in `chat_history` mode the short follow-up turn (instruction,
        history and closing; the system prompt is in the first turn).
        """
        instr = instruction.rstrip(".")
        mode = "language" if self.options.language_only else "vision"
        if not history:
            return (
                self._system_prompt(actions, replan=False)
                + _fill(self._s["instruction"], instruction=instr)
                + _fill(self._s[f"first_closing_{mode}"], max_action_id=actions.max_id)
            )
        if self.options.chat_history:
            return (
                _fill(self._s["chat_instruction"], instruction=instr)
                + self._history_block(actions, history)
                + self._replan_closing(instr, actions)
            )
        return (
            self._system_prompt(actions, replan=True)
            + _fill(self._s["instruction"], instruction=instr)
            + self._history_block(actions, history)
            + self._replan_closing(instr, actions)
        )

    def call_text(
        self, instruction: str, actions: ActionSpace, history: Sequence[HistoryEntry] = ()
    ) -> str:
        """The text of one call's user turn: `render_text`, plus the output-format template
        for the model names the harness appends it for (PL/vlm_planner.py:202-203)."""
        text = self.render_text(instruction, actions, history)
        if harness_profile(self.options.harness_model).format_template:
            text += format_template(self.options.language_only)
        return text

    def user_message(self, text: str, image_url: str | None) -> dict[str, Any]:
        """One OpenAI-format user message; the image goes before the text unless configured."""
        parts: list[dict[str, Any]] = [{"type": "text", "text": text}]
        if image_url is not None and not self.options.language_only:
            media = harness_profile(self.options.harness_model).image_media_type
            if media is not None:  # the route's convert_format_2gemini / _2claude
                image_url = relabel_image(image_url, media)
            image = {"type": "image_url", "image_url": {"url": image_url}}
            if self.options.image_position == "before":
                parts.insert(0, image)
            else:
                parts.append(image)
        return {"role": "user", "content": parts}

    def messages(
        self,
        instruction: str,
        actions: ActionSpace,
        history: Sequence[HistoryEntry] = (),
        image_url: str | None = None,
        previous_turns: Sequence[ChatTurn] = (),
        observation_text: str | None = None,
    ) -> tuple[list[dict[str, Any]], str]:
        """The chat messages of one call and the text of its (last) user turn.

        EmbodiedBench sends no system message: the whole prompt is one user message, or in
        `chat_history` mode the running conversation: every earlier turn with the model's reply,
        usable or not (PL/vlm_planner.py:209-213, 244-249).
        """
        turns = previous_turns if self.options.chat_history else ()
        text = self.call_text(instruction, actions, history)
        if self.options.include_observation_text and observation_text:
            text = f"{text}\n\n## Current observation: {observation_text}"
        msgs: list[dict[str, Any]] = []
        for turn in turns:
            msgs.append(self.user_message(turn.user_text, turn.image_url))
            msgs.append(
                {"role": "assistant", "content": [{"type": "text", "text": turn.assistant_text}]}
            )
        msgs.append(self.user_message(text, image_url))
        return msgs, text


_LISTING_LINE = re.compile(r"^action id (\d+): (.*?)(?:, |\.)?$")


def actions_from_prompt(text: str) -> ActionSpace | None:
    """Recover the action list from a prompt in the harness format ('action id i: name').

    Used when a harness sends its own prompt (the OpenAI-compatible route): returns None unless
    the ids found run 0..N-1 without gaps.
    """
    found: dict[int, str] = {}
    for line in text.split("\n"):
        m = _LISTING_LINE.match(line)
        if m and int(m.group(1)) not in found:
            found[int(m.group(1))] = m.group(2)
    if not found or sorted(found) != list(range(len(found))):
        return None
    try:
        return ActionSpace.of([found[i] for i in range(len(found))])
    except ConfigError:
        return None
