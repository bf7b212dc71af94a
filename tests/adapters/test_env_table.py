"""The env table: gathered from the adapter packages and from installed plugins' entry points."""

from __future__ import annotations

import importlib.metadata

import gymnasium
import pytest

from agent_runtime import envs
from agent_runtime.envinfo import EnvInfo
from agent_runtime.errors import UnknownEnvironment


def test_every_adapter_package_declares_its_envs():
    import agent_runtime.adapters as adapters

    ids = {info.env_id for info in adapters.ENVS}
    assert {"EB-Habitat-v0", "EB-Alfred-v0", "VAB-OmniGibson-v0", "VAB-Minecraft-v0"} <= ids
    assert set(adapters.REGISTERED_IDS) <= set(gymnasium.registry)
    assert envs.resolve_env("minecraft").env_id == "VAB-Minecraft-v0"
    with pytest.raises(UnknownEnvironment, match="habitat"):
        envs.resolve_env("nope")


class _EntryPoint:
    def __init__(self, value: object) -> None:
        self.value = value

    def load(self) -> object:
        return self.value


def test_a_plugin_adds_an_env_through_its_entry_point(monkeypatch):
    info = EnvInfo(
        "Toy-Plugin-v0",
        "agent_runtime.adapters.eb_habitat",
        "eb_habitat",
        ("base",),
        2,
        entry_point="agent_runtime.adapters.eb_habitat.env:HabitatEnv",
        aliases=("toy-plugin",),
    )

    def entry_points(group: str) -> list[_EntryPoint]:
        return [_EntryPoint((info,))] if group == envs.PLUGIN_GROUP else []

    monkeypatch.setattr(importlib.metadata, "entry_points", entry_points)
    monkeypatch.setattr(envs, "ENVS", envs._EnvTable())
    assert envs.resolve_env("toy-plugin") is info
    assert "toy-plugin" in envs.known_names() and "EB-Habitat-v0" in envs.known_names()
    env = envs.make_env("toy-plugin")
    try:
        obs, reset_info = env.reset(seed=0, options={"episode_id": "base/0"})
        assert reset_info["instruction"]
    finally:
        env.close()
    assert "Toy-Plugin-v0" in gymnasium.registry
    del gymnasium.registry["Toy-Plugin-v0"]
