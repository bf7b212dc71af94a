"""EmbodiedBench training examples (paper eqs. 5–9): a success example per expert step and a
failure example per injected, executed failure, in the INFUSER serving prompt."""

from __future__ import annotations

from typing import Any

from agent_runtime.formats.eb.prompting import EBPromptBuilder, HistoryEntry, PromptOptions
from agent_runtime.formats.eb.synth import prompts
from agent_runtime.formats.eb.synth.annotate import dump
from agent_runtime.formats.eb.synth.trajectory import FailureOutcome, Trajectory
from agent_runtime.synth.examples import Example
from agent_runtime.synth.records import Annotation


def _builder(family: str, split: str, n_shot: int) -> EBPromptBuilder:
    # The INFUSER prompt the runtime serves with (`--prompt infuser --n-shot N`); text-only
    # simulators.
    options = PromptOptions(variant="infuser", n_shot=n_shot, language_only=True)
    return EBPromptBuilder(family, options, split)


def success_example(
    traj: Trajectory, t: int, annotation: Annotation, family: str, n_shot: int = 10
) -> Example:
    """x = (g, h_t), y = (r_t, a*[t:T])  (eqs. 5, 6)."""
    history = [HistoryEntry(s.action_id, s.feedback) for s in traj.steps[:t]]
    text = _builder(family, traj.split, n_shot).render_text(traj.instruction, traj.actions, history)
    return Example(
        "success",
        traj.env,
        traj.episode_id,
        traj.split,
        t,
        text,
        dump(annotation, traj.plan[t:], traj.actions, language_only=True),
        meta={"annotation": annotation.source},
    )


def failure_example(
    traj: Trajectory,
    t: int,
    failure: FailureOutcome,
    annotation: Annotation,
    family: str,
    guidance: bool,
    layout: str,
    injected: dict[str, Any],
    n_shot: int = 10,
) -> Example:
    """x = (g, h_fail, a_fail, o_fail[, a*_fail]), y = (r_recovery, a*[t_fail:T])  (eqs. 7, 8)."""
    if layout == "paper":
        text = prompts.failure_recovery(
            traj, t, failure.action_id, failure.feedback, failure.recovery, guidance, sft=True
        )
    else:
        history = [HistoryEntry(s.action_id, s.feedback) for s in traj.steps[:t]]
        history.append(HistoryEntry(failure.action_id, failure.feedback))
        text = _builder(family, traj.split, n_shot).render_text(
            traj.instruction, traj.actions, history
        )
        if guidance:
            text += prompts.guidance_block(failure.recovery, traj.actions)
    return Example(
        "failure",
        traj.env,
        traj.episode_id,
        traj.split,
        t,
        text,
        dump(annotation, failure.recovery, traj.actions, language_only=True),
        meta={
            "annotation": annotation.source,
            "failed_action_id": failure.action_id,
            "failed_action": traj.actions[failure.action_id],
            "feedback": failure.feedback,
            "failed_action_succeeded": failure.success,
            "expert_action": traj.steps[t].action_name,
            "recovered": failure.recovered,
            "guidance": guidance,
            "layout": layout,
            **injected,
        },
    )
