"""The real-EBHabEnv wrapper against a fake with EBHabEnv's interface (old gym API)."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from agent_runtime.adapters.eb_habitat.data import load_data
from agent_runtime.adapters.eb_habitat.real import RealHabitatEnv
from agent_runtime.errors import MissingDependency
from agent_runtime.formats.eb.episode import EpisodeConfig, run_episode
from tests.fakes.scripted import ScriptedPolicy, plan_json


class FakeEBHabEnv:
    """Mimics EBHabEnv: reset() -> obs, step(a) -> (obs, reward, done, info)."""

    def __init__(self, eval_set: str, **kwargs):
        self.eval_set = eval_set
        self.language_skill_set = load_data().action_names
        self.episode_language_instruction = ""
        self._steps = 0
        self.closed = False

    def reset(self):
        self._steps = 0
        self.episode_language_instruction = "Move the apple to the sofa"
        return {"head_rgb": np.zeros((4, 4, 3), dtype=np.uint8)}

    def step(self, action):
        self._steps += 1
        ok = action != 33 or self._steps > 1
        success = self._steps >= 2 and action == 56
        info = {
            "env_feedback": "Last action executed successfully."
            if ok
            else "Last action is invalid.",
            "last_action_success": float(ok),
            "task_success": float(success),
            "task_progress": 1.0 if success else 0.5,
        }
        return (
            {"head_rgb": np.zeros((4, 4, 3), dtype=np.uint8)},
            0.0,
            success or self._steps >= 30,
            info,
        )

    def close(self):
        self.closed = True


def make(**kw):
    return RealHabitatEnv(
        split="base",
        env_factory=FakeEBHabEnv,
        encode_image=lambda f: "data:image/png;base64,AA",
        **kw,
    )


def test_wrapper_maps_the_harness_interface():
    env = make()
    obs, info = env.reset(options={"episode_id": "base/0"})
    assert info["instruction"] == "Move the apple to the sofa" and len(info["actions"]) == 70
    assert obs["image_url"].startswith("data:image/png")
    obs, reward, terminated, truncated, info = env.step(33)
    assert info["feedback"] == "Last action is invalid." and info["action_success"] is False
    env.close()
    assert env._inner.closed


def test_episode_loop_sends_the_image_with_the_vision_prompt():
    env = make()
    policy = ScriptedPolicy([plan_json(12, 56)])
    result = asyncio.run(run_episode(env, policy, "base/0", EpisodeConfig()))
    content = policy.requests[0].messages[0]["content"]
    assert [p["type"] for p in content] == ["image_url", "text"]
    assert "describe current visual state from the image" in content[1]["text"]
    assert "visual_state_description" in policy.requests[0].response_schema["properties"]
    assert result.record.success


def test_missing_embodiedbench_names_the_extra():
    with pytest.raises(MissingDependency, match=r"infuser-runtime\[habitat-real\]"):
        RealHabitatEnv()
