"""The Minecraft harness's check of `execute` prompts (`MCS/env/prompt_examiner.py`).

The executor (STEVE-1) only follows short verb-object phrases; the harness refuses other prompts
with these messages, suggesting the two reference prompts closest by sentence BLEU. BLEU comes
from nltk (smoothing method 4), as in the harness, so the suggestions are the same.
"""

from __future__ import annotations

from functools import lru_cache

# MC/prompt.py::REFERENCES, in order (ties in BLEU keep this order, as the harness's stable sort).
REFERENCES: tuple[str, ...] = (
    "chop down the tree",
    "break leaves",
    "collect seeds",
    "break a flower",
    "dig down",
    "break stone, obtain iron ore",
    "break gold_ore blocks",
    "mine diamond ore",
    "kill sheep",
    "milk cow",
    "combat spider",
    "find a river",
    "break stones",
    "break sand blocks",
    "move out of the cave",
)


def _bleu(reference: str, candidate: str) -> float:
    try:
        from nltk.translate.bleu_score import (  # type: ignore[import-untyped]
            SmoothingFunction,
            sentence_bleu,
        )
    except ImportError as exc:  # nltk is a core dependency; this guards broken installs
        from agent_runtime.errors import MissingDependency

        raise MissingDependency("nltk", "dev") from exc
    return float(
        sentence_bleu(
            [reference.split()], candidate.split(), smoothing_function=SmoothingFunction().method4
        )
    )


@lru_cache(maxsize=4096)
def similar_references(prompt: str) -> tuple[str, str]:
    scores = sorted(((r, _bleu(r, prompt)) for r in REFERENCES), key=lambda x: x[1], reverse=True)
    return scores[0][0], scores[1][0]


def check_prompt(prompt: str) -> tuple[bool, str]:
    """(accepted, message) exactly as `prompt_examiner.check_prompt`."""
    words = prompt.split()

    def has(*options: str) -> bool:
        return any(o in words for o in options)

    if has("craft", "Craft"):
        return False, "Error: You cannot use `execute` to craft items. Use `craft` instead."
    if has("smelt", "Smelt"):
        return False, "Error: You cannot use `execute` to smelt items. Use `smelt` instead."
    if has("equip", "Equip"):
        return False, "Error: You cannot use `execute` to equip items. Use `equip` instead."
    if has("crafting_table", "Crafting_table") or any(
        p in prompt for p in ("crafting table", "Crafting table", "craft table", "Craft table")
    ):
        return False, (
            "Error: You cannot use `execute` to craft items or place the crafting_table. "
            "Directly use `craft` instead. No need to place the crafting_table."
        )
    if has("furnace", "Furnace"):
        return False, (
            "Error: You cannot use `execute` to smelt items or place the furnace. "
            "Directly use `smelt` instead."
        )
    if has("use", "Use") and has("to", "on"):
        return False, (
            "Error: the prompt should be a **verb-object phrases**. "
            "You may `equip` something first and then call the executor."
        )
    message = ""
    if has("and", "And"):
        message = (
            "Error: No complex sentences allowed. "
            "Keep the prompt a simple **verb-object phrases**, like "
        )
    if len(words) >= 8:
        message = (
            "Error: the prompt is too long. Keep the prompt a simple **verb-object phrases**, like "
        )
    if message:
        first, second = similar_references(prompt)
        return False, message + f"`{first}` or `{second}`."
    return True, ""
