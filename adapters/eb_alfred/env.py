"""`EB-Alfred-v0`: the symbolic EB-ALFRED simulator as a gymnasium environment.

`reset(options={"episode_id": "base/3"})` loads eval episode 3 of the base split (a real ALFRED
trial and EmbodiedBench's instruction for it); the action list is the 162 global actions plus
the scene's extras, so it changes per episode (`info["actions"]`). `step(action_id)` runs one
skill with EB-ALFRED's rules and feedback; done on success, at 30 steps or at 10 invalid actions.
"""

from __future__ import annotations

import string
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agent_runtime.adapters.eb_alfred import SPLITS
from agent_runtime.adapters.eb_alfred.data import AlfredData, load_data
from agent_runtime.adapters.eb_alfred.expert import expert_plan
from agent_runtime.adapters.eb_alfred.goals import goal_conditions
from agent_runtime.adapters.eb_alfred.scene import build_scene
from agent_runtime.adapters.eb_alfred.sim import KNIVES, AlfredOptions, AlfredSim, AlfState
from agent_runtime.envs import parse_episode_id

MAX_EPISODE_STEPS = 30  # EBAlfEnv._max_episode_steps
MAX_INVALID_ACTIONS = 10  # EBAlfEnv._max_invalid_actions
OBS_MAX_CHARS = 4096


def env_feedback(message: str, sim: AlfredSim) -> str:
    """EBAlfEnv.get_env_feedback, including the 'is not visible because it is in' rewrite."""
    if not message:
        return "Last action executed successfully."
    if "is not visible" in message and "|" in message:
        obj = message.split(" is not visible")[0]
        recep_id = message.split("because it is in ")[1].split(". Note")[0]
        recep = sim.s.scene.id_to_name.get(recep_id, recep_id.split("|")[0])
        message = (
            f"{obj} is not visible because it is in {recep}. Go there to pick the object instead."
        )
    return f"Last action is invalid. {message}"


class AlfredEnv(gym.Env[dict[str, str], np.int64]):
    metadata = {"render_modes": ["ansi"], "render_fps": 1}

    def __init__(
        self,
        split: str = "base",
        render_mode: str | None = None,
        reset_put_count: bool = False,
        check_receptacle_types: bool = False,
        physics_messages: bool = False,
    ) -> None:
        if split not in SPLITS:
            raise ValueError(f"unknown EB-ALFRED split {split!r}; known: {', '.join(SPLITS)}")
        self.data: AlfredData = load_data()
        self.split = split
        self.render_mode = render_mode
        self.options = AlfredOptions(reset_put_count, check_receptacle_types, physics_messages)
        # N differs per scene: the space is resized at every reset (162 global + the extras).
        self.action_space: spaces.Discrete = spaces.Discrete(len(self.data.global_actions))
        self.observation_space: spaces.Dict = spaces.Dict(  # type: ignore[assignment]
            {"text": spaces.Text(max_length=OBS_MAX_CHARS, min_length=0, charset=string.printable)}
        )
        self.actions: list[str] = []
        self.sim: AlfredSim | None = None
        self.trial: dict[str, Any] = {}
        self._put_count: dict[str, int] = {}  # kept across resets, like the harness
        self._steps = 0
        self._invalid = 0
        self._progress = 0.0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, str], dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        if "episode_id" in options:
            split, index = parse_episode_id(options["episode_id"], SPLITS)
        else:
            split = str(options.get("split", self.split))
            index = int(options.get("index", self.np_random.integers(50)))
        rows = self.data.raw["splits"][split]
        if not 0 <= index < len(rows):
            raise ValueError(f"{split} has episodes 0..{len(rows) - 1}, not {index}")
        record = rows[index]
        self.trial = self.data.trial(record["trial"])
        scene = build_scene(self.data, record["trial"])
        if self.options.reset_put_count:
            self._put_count = {}
        state = AlfState(scene, put_count=self._put_count)
        self.sim = AlfredSim(self.data, state, self.options)
        self.actions = self.data.global_actions + scene.extra_actions
        self.action_space = spaces.Discrete(len(self.actions), seed=self.np_random)
        self.instruction = record["instruction"]
        self.episode_id = f"{split}/{index}"
        self._steps = self._invalid = 0
        self._progress = 0.0
        info = {
            "instruction": self.instruction,
            "actions": list(self.actions),
            "global_actions": list(self.data.global_actions),
            "split": split,
            "episode_id": self.episode_id,
            "task_type": self.trial["task_type"],
            "trial": record["trial"],
            "task_progress": 0.0,
            "task_success": False,
        }
        return self._obs(), info

    def step(
        self, action: np.int64 | int
    ) -> tuple[dict[str, str], float, bool, bool, dict[str, Any]]:
        if self.sim is None:
            raise RuntimeError("call reset() before step()")
        if not 0 <= int(action) < len(self.actions):
            raise ValueError(f"action must be an int in 0..{len(self.actions) - 1}, got {action!r}")
        name = self.actions[int(action)]
        context = self._failure_context(name)
        message = self.sim.step(name)
        ok = message == ""
        self._steps += 1
        self._invalid += 0 if ok else 1
        got, total = goal_conditions(self.sim, self.trial["task_type"], self.trial["pddl_params"])
        progress = got / total
        success = got == total
        reward = progress - self._progress
        self._progress = progress
        truncated = not success and (
            self._steps >= MAX_EPISODE_STEPS or self._invalid >= MAX_INVALID_ACTIONS
        )
        feedback = env_feedback(message, self.sim)
        s = self.sim.s
        info: dict[str, Any] = {
            "feedback": feedback,
            "env_feedback": feedback,
            "action_success": ok,
            "last_action_success": 1.0 if ok else 0.0,
            "task_success": success,
            "task_progress": progress,
            "action_id": int(action),
            "action_description": name,
            "env_step": self._steps,
            "num_invalid_actions": self._invalid,
            "instruction": self.instruction,
            "object_states": {
                "cooled_objects": sorted(s.cooled),
                "heated_objects": sorted(s.heated),
                "cleaned_objects": sorted(s.cleaned),
                "visible_objs": sorted(o.oid for o in s.objs.values() if self.sim.visible(o)),
            },
        }
        if not ok:
            info["failure_context"] = context
        return self._obs(), reward, success, truncated, info

    def _failure_context(self, name: str) -> dict[str, object]:
        assert self.sim is not None
        s = self.sim.s
        held = s.objs.get(s.holding or "")
        ctx: dict[str, object] = {
            "holding": held is not None,
            "holding_knife": bool(held and held.type in KNIVES),
        }
        if name == "put down the object in hand" and s.cur_receptacle is not None:
            receps = self.sim._receptacles_for(s.cur_receptacle)
            ctx["recep_closed"] = bool(receps) and all(r.openable and not r.is_open for r in receps)
        target = name.split(" ")[-1]
        found = [
            o
            for o in s.objs.values()
            if o.oid.split("|")[0].lower() == target.lower()
            or o.oid == s.scene.name_to_id.get(target)
        ]
        if found:
            ctx["target_exists"] = True
            ctx["target_enclosed"] = all(self.sim.enclosed(o) for o in found)
            if name.startswith(("open ", "close ")):
                ctx["already_in_state"] = any(
                    o.is_open == name.startswith("open ") for o in found if o.openable
                )
            if name.startswith(("turn on ", "turn off ")):
                ctx["already_in_state"] = any(
                    o.is_on == name.startswith("turn on ") for o in found if o.toggleable
                )
        else:
            ctx["target_exists"] = False
        return ctx

    def expert_plan(self) -> list[int]:
        """The expert's plan from the current true state, as action ids."""
        if self.sim is None:
            raise RuntimeError("call reset() before expert_plan()")
        names = expert_plan(
            self.data,
            self.sim.s,
            self.trial["task_type"],
            self.trial["pddl_params"],
            self.actions,
            self.options,
        )
        index = {n: i for i, n in enumerate(self.actions)}
        return [index[n] for n in names]

    def record_plan(self) -> list[int]:
        """The ALFRED record's own high-level plan as action ids, from the current state."""
        if self.sim is None:
            raise RuntimeError("call reset() before record_plan()")
        from agent_runtime.adapters.eb_alfred.replay import replay_high_pddl

        probe = AlfredSim(self.data, self.sim.s.copy(), self.options)
        names, _ = replay_high_pddl(probe, self.trial["high_pddl"])
        index = {n: i for i, n in enumerate(self.actions)}
        return [index[n] for n in names if n in index]

    def render(self) -> str | None:
        return self._obs()["text"] if self.render_mode == "ansi" else None

    def _obs(self) -> dict[str, str]:
        return {"text": observation_text(self.sim)[:OBS_MAX_CHARS] if self.sim else ""}


def observation_text(sim: AlfredSim | None) -> str:
    """What the robot sees: where it is, what is visible there, what it holds."""
    if sim is None:
        return ""
    s = sim.s
    where = (
        s.scene.id_to_name.get(s.agent or "", (s.agent or "").split("|")[0])
        if s.agent
        else "its start position"
    )
    seen = sorted(
        {
            s.scene.id_to_name.get(o.oid, o.type)
            for o in s.objs.values()
            if o.oid != s.agent and o.oid != s.holding and sim.visible(o) and o.pos is not None
        }
    )
    held = s.objs[s.holding].type if s.holding else "nothing"
    visible = ", ".join(seen) if seen else "nothing"
    text = f"The robot is at {where}. Visible: {visible}. Holding: {held}."
    return "".join(ch for ch in text if ch in string.printable)
