"""Real envs without their simulator fail fast with a message that says what to do."""

from __future__ import annotations

import socket
import time
import tomllib

import pytest

from agent_runtime.envs import make_env
from agent_runtime.errors import AgentRuntimeError, MissingDependency
from tests.conftest import REPO


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.parametrize("env", ["VAB-Minecraft-Real-v0", "VAB-OmniGibson-Real-v0"])
def test_a_real_vab_env_without_a_container_fails_at_its_connect_deadline(env):
    e = make_env(env, port=_free_port(), connect_timeout=0.6)
    start = time.monotonic()
    with pytest.raises(AgentRuntimeError) as info:
        e.reset(seed=0, options={"episode_id": "test/0"})
    e.close()
    assert time.monotonic() - start < 3.0
    message = str(info.value)
    assert "within 0.6 s" in message and "launch=" in message and "\n" not in message


def test_the_default_connect_deadline_is_30_s_and_longer_with_launch():
    from agent_runtime.adapters.vab_real import CONNECT_TIMEOUT, RealMinecraftEnv

    assert CONNECT_TIMEOUT == 30.0
    assert RealMinecraftEnv().connect_timeout == 30.0
    assert RealMinecraftEnv(launch="true {port}").connect_timeout > 30.0


@pytest.mark.parametrize(
    ("env", "extra"), [("EB-Habitat-Real-v0", "habitat-real"), ("EB-Alfred-Real-v0", "alfred-real")]
)
def test_eb_real_envs_name_an_install_path_that_exists(env, extra):
    pytest.importorskip("PIL")
    with pytest.raises(MissingDependency) as info:
        make_env(env).reset(seed=0, options={"episode_id": "base/0"})
    message = str(info.value)
    assert "git clone https://github.com/EmbodiedBench/EmbodiedBench" in message
    assert f"infuser-runtime[{extra}]" in message
    extras = tomllib.loads((REPO / "pyproject.toml").read_text())["project"][
        "optional-dependencies"
    ]
    assert extra in extras
