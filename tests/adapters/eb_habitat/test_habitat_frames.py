"""Rendered frames of the symbolic EB-Habitat (`render_frames=True`) and the PNG encoder."""

from __future__ import annotations

import base64
import io
import json
import zlib

import gymnasium
import pytest
from gymnasium.utils.env_checker import check_env

import agent_runtime.adapters  # noqa: F401  (registers the ids)
from agent_runtime.adapters.eb_habitat import frames
from agent_runtime.adapters.eb_habitat.data import load_data
from agent_runtime.cli import run_main
from agent_runtime.envs import check_env_kwargs, make_env
from agent_runtime.errors import ConfigError
from agent_runtime.png import encode_png
from tests.fakes.openai_server import FakeOpenAIServer

Image = pytest.importorskip("PIL.Image")
DATA = load_data()
ID = {a.name: a.action_id for a in DATA.actions}


def decode(url: str) -> tuple[tuple[int, int], bytes]:
    assert url.startswith("data:image/png;base64,")
    img = Image.open(io.BytesIO(base64.b64decode(url.split(",", 1)[1])))
    assert img.format == "PNG" and img.mode == "RGB"
    return img.size, img.tobytes()


def pixel(rgb: bytes, x: int, y: int) -> tuple[int, ...]:
    i = 3 * (y * frames.WIDTH + x)
    return tuple(rgb[i : i + 3])


def test_png_encoder_round_trips_through_pillow():
    w, h = 5, 3
    rgb = bytes(v for y in range(h) for x in range(w) for v in (x * 40, y * 80, 7))
    png = encode_png(w, h, rgb)
    img = Image.open(io.BytesIO(png))
    assert img.size == (w, h) and img.tobytes() == rgb
    # every chunk's CRC is right (Pillow checks them only when asked)
    pos = 8
    while pos < len(png):
        n = int.from_bytes(png[pos : pos + 4], "big")
        kind, data = png[pos + 4 : pos + 8], png[pos + 8 : pos + 8 + n]
        crc = int.from_bytes(png[pos + 8 + n : pos + 12 + n], "big")
        assert zlib.crc32(kind + data) == crc
        pos += 12 + n
    with pytest.raises(ValueError):
        encode_png(w, h, rgb[:-1])


def test_frames_are_off_by_default_and_deterministic():
    plain = make_env("habitat")
    obs, _ = plain.reset(seed=0, options={"episode_id": "base/0"})
    assert set(obs) == {"text"}
    a, b = make_env("habitat", render_frames=True), make_env("habitat", render_frames=True)
    obs_a, _ = a.reset(seed=0, options={"episode_id": "base/0"})
    obs_b, _ = b.reset(seed=5, options={"episode_id": "base/0"})
    assert obs_a["image_url"] == obs_b["image_url"] and obs_a["text"] == obs["text"]
    size, rgb = decode(obs_a["image_url"])
    assert size == (frames.WIDTH, frames.HEIGHT)
    # the robot starts in the start cell, outlined in white
    x, y = (
        (frames.START_CELL % frames.COLS) * frames.TILE,
        (frames.START_CELL // frames.COLS) * frames.TILE,
    )
    assert pixel(rgb, x, y) == frames.ROBOT


def test_the_frame_shows_what_the_observation_text_says():
    env = make_env("habitat", render_frames=True)
    obs, _ = env.reset(seed=0, options={"episode_id": "base/0"})
    start = obs["image_url"]
    obs, *_ = env.step(ID["navigate to the table 1"])
    assert "It sees on the table 1: rubriks cube, strawberry, toy airplane." in obs["text"]
    _, rgb = decode(obs["image_url"])
    place = next(
        i
        for i, p in enumerate(frames.places(DATA))
        if "receptacle_aabb_Tbl1_Top1_frl_apartment_table_01" in p
    )
    x, y = (place % frames.COLS) * frames.TILE, (place // frames.COLS) * frames.TILE
    assert pixel(rgb, x, y) == frames.ROBOT  # the robot's tile is outlined
    seen = [pixel(rgb, x + 3 + k * (frames.OBJECT + 1), y + 3) for k in range(4)]
    expected = [frames._colour(c, 140, 116) for c in ("rubriks cube", "strawberry", "toy airplane")]
    assert seen[:3] == expected and seen[3] != expected[-1]  # three objects, then the tile
    obs, _, _, _, info = env.step(ID["pick up the strawberry"])
    assert info["action_success"] and "holding the strawberry" in obs["text"]
    _, held = decode(obs["image_url"])
    hx, hy = (
        (frames.HAND_CELL % frames.COLS) * frames.TILE,
        (frames.HAND_CELL // frames.COLS) * frames.TILE,
    )
    assert pixel(held, hx + frames.TILE // 2, hy + frames.TILE // 2) == expected[1]
    assert len({start, obs["image_url"]}) == 2


def test_a_closed_drawer_hides_its_contents():
    env = make_env("habitat", render_frames=True)
    env.reset(seed=0, options={"episode_id": "base/0"})
    obs, *_ = env.step(ID["navigate to the cabinet 7"])
    assert "is closed" in obs["text"]
    _, rgb = decode(obs["image_url"])
    place = next(i for i, p in enumerate(frames.places(DATA)) if "cab_push_point_7" in p)
    x, y = (place % frames.COLS) * frames.TILE, (place // frames.COLS) * frames.TILE
    assert pixel(rgb, x + frames.TILE // 2, y + frames.TILE // 2) == frames.CLOSED


def test_rgb_array_render_and_the_gymnasium_checker():
    env = gymnasium.make("EB-Habitat-v0", render_frames=True, render_mode="rgb_array")
    obs, _ = env.reset(seed=0, options={"episode_id": "base/0"})
    array = env.render()
    assert array.shape == (frames.HEIGHT, frames.WIDTH, 3)
    assert array.tobytes() == decode(obs["image_url"])[1]
    check_env(env.unwrapped, skip_render_check=True)


def test_env_options_are_checked_before_any_episode():
    check_env_kwargs("habitat", {"render_frames": True})
    with pytest.raises(ConfigError, match="takes no option 'render_frame'"):
        check_env_kwargs("habitat", {"render_frame": True})
    with pytest.raises(ConfigError, match="'render_frames' is bool"):
        check_env_kwargs("habitat", {"render_frames": "yes"})
    check_env_kwargs("habitat-real", {"anything": 1})  # the real wrapper forwards **kwargs


def test_agent_run_sends_the_frames_to_the_model(tmp_path, capsys):
    out = tmp_path / "frames"
    with FakeOpenAIServer() as srv:
        args = ["--env", "habitat", "--episodes", "1", "--split", "base", "--policy", "openai"]
        args += ["--model", "fake", "--base-url", srv.base_url, "--out", str(out)]
        assert (
            run_main([*args, "--env-option", "render_frames=true", "--no-progress", "--no-report"])
            == 0
        )
        requests = srv.requests
    options = json.loads((out / "config.json").read_text())["options"]
    assert options["env_option"] == ["render_frames=true"]
    urls = []
    for body in requests:
        parts = body["messages"][-1]["content"]
        assert parts[0]["type"] == "image_url" and parts[1]["type"] == "text"  # image first
        urls.append(parts[0]["image_url"]["url"])
        assert decode(urls[-1])[0] == (frames.WIDTH, frames.HEIGHT)
    # the vision prompt asks for the visual state description
    assert "visual_state_description" in json.dumps(requests[0]["response_format"])
    assert len(requests) > 1 and len(set(urls)) > 1  # the frame follows the robot
    for bad in (["--env-option", "render_frames"], ["--env-option", "nope=1"]):
        assert (
            run_main(["--env", "habitat", "--episodes", "1", "--out", str(tmp_path / "x"), *bad])
            == 2
        )
    err = capsys.readouterr().err
    assert "--env-option: expected KEY=VALUE" in err and "takes no option 'nope'" in err
