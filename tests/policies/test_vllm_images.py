"""Images through a real engine: the embedded `tiny-vlm` (a random-weight Idefics3) on vLLM.

Each check compares the engine's own prompt token count with the count of the same prompt
without its image(s): the difference must be exactly what Idefics3 turns one image into, computed
here from the model's saved config, so an image the engine dropped (or never decoded) fails.
Run in the CI's vllm-cpu stage (`agent-model fetch tiny-vlm`, then `pytest -m vllm`).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agent_runtime.actions import ActionSpace
from agent_runtime.adapters.eb_habitat.data import load_data
from agent_runtime.formats.eb.prompting import (
    EBPromptBuilder,
    HistoryEntry,
    PromptOptions,
    prompt_sha256,
)

pytestmark = [
    pytest.mark.vllm,
    # torch, vllm and transformers raise deprecation and resource warnings of their own.
    pytest.mark.filterwarnings(
        "ignore::DeprecationWarning",
        "ignore::FutureWarning",
        "ignore::UserWarning",
        "ignore::ResourceWarning",
        "ignore::pytest.PytestUnraisableExceptionWarning",
    ),
]
INSTR = "Move the apple to the sofa"


@pytest.fixture(scope="module")
def model_dir() -> Path:
    from agent_runtime.models import fetch

    return fetch("tiny-vlm")


@pytest.fixture(scope="module")
def image_tokens(model_dir: Path) -> int:
    """Idefics3 with image splitting off replaces each `<image>` placeholder by
    `<fake_token_around_image><global-img>` + image_seq_len x `<image>` + `<fake_token_around_image>`
    (vLLM's idefics3.py, get_image_repl), image_seq_len = (image_size / patch_size)^2 / scale^2
    (the pixel shuffle)."""
    config = json.loads((model_dir / "config.json").read_text())
    processor = json.loads((model_dir / "processor_config.json").read_text())
    vision = config["vision_config"]
    seq_len = (vision["image_size"] // vision["patch_size"]) ** 2 // config["scale_factor"] ** 2
    assert processor["image_seq_len"] == seq_len
    assert processor["image_processor"]["do_image_splitting"] is False
    return seq_len + 3


@pytest.fixture(scope="module")
def tokenizer(model_dir: Path):
    from transformers import AutoTokenizer

    return AutoTokenizer.from_pretrained(str(model_dir))


def text_tokens(tokenizer, text: str) -> int:
    """Tokens of a one-user-turn prompt with no image, as the engine would count them."""
    chat = [{"role": "user", "content": text}]
    prompt = tokenizer.apply_chat_template(chat, tokenize=False, add_generation_prompt=True)
    return len(tokenizer(prompt)["input_ids"])


@pytest.fixture(scope="module")
def frames() -> list[str]:
    """Two real PNG frames (data URLs) of the symbolic EB-Habitat scene."""
    from agent_runtime.envs import make_env

    env = make_env("habitat", render_frames=True)
    obs, info = env.reset(seed=0, options={"episode_id": "base/0"})
    first = obs["image_url"]
    obs, *_ = env.step(info["actions"].index("navigate to the table 1"))
    assert obs["image_url"] != first
    return [first, obs["image_url"]]


@pytest.fixture(scope="class")
def client():
    from fastapi.testclient import TestClient

    from agent_runtime.policies.vllm_backend import VLLMPolicy
    from server import ServerSettings, create_app

    settings = ServerSettings(served_model_names=("tiny-vlm",), access_log=False)
    app = create_app(settings, policy=VLLMPolicy("tiny-vlm", mode="inproc"))
    with TestClient(app) as c:  # one engine for the class; the lifespan closes it
        yield c


class TestThroughTheServer:
    def test_chat_completions_image_parts_reach_the_engine(self, client, frames, image_tokens):
        def usage(*images: str) -> int:
            parts = [{"type": "image_url", "image_url": {"url": url}} for url in images]
            parts.append({"type": "text", "text": "What is in the picture?"})
            body = {"model": "tiny-vlm", "messages": [{"role": "user", "content": parts}]}
            r = client.post("/v1/chat/completions", json={**body, "max_tokens": 4})
            assert r.status_code == 200, r.text
            return int(r.json()["usage"]["prompt_tokens"])

        text_only = usage()
        assert usage(frames[0]) == text_only + image_tokens
        assert usage(frames[0], frames[1]) == text_only + 2 * image_tokens
        # the image path turns unreadable data into a client error, not an engine crash
        bad = {"type": "image_url", "image_url": {"url": "data:image/png;base64,bm90IGEgcG5n"}}
        r = client.post(
            "/v1/chat/completions",
            json={"model": "tiny-vlm", "messages": [{"role": "user", "content": [bad]}]},
        )
        assert r.status_code == 422 and "not a readable base64 image" in r.text

    def test_act_with_an_observation_image_reaches_the_engine(
        self, client, frames, tokenizer, image_tokens
    ):
        options = {"response_schema": "constrained", "max_text_length": 16, "max_plan_items": 3}
        history = [
            {"action": "navigate to the table 1", "feedback": "Last action executed successfully"}
        ]
        body = {"env": "habitat", "instruction": INSTR, "history": history, "options": options}
        builder = EBPromptBuilder("eb_habitat", PromptOptions(language_only=False))
        names = load_data().action_names
        past = [HistoryEntry(names.index(history[0]["action"]), history[0]["feedback"])]
        _, text = builder.messages(INSTR, ActionSpace.of(names), past)
        # a data URL and bare base64 are both accepted
        for image in (frames[1], frames[1].split(",", 1)[1]):
            r = client.post("/act", json={**body, "observation": {"image": image}})
            assert r.status_code == 200, r.text
            out = r.json()
            assert out["diagnostics"]["prompt_sha256"] == prompt_sha256(text)  # the vision prompt
            assert out["usage"]["prompt_tokens"] == text_tokens(tokenizer, text) + image_tokens
            assert out["diagnostics"]["status"] == "ok" and out["plan"], (
                out["raw_text"],
                out["diagnostics"],
            )


def test_agent_run_sends_rendered_frames_through_the_engine(tmp_path, tokenizer, image_tokens):
    from agent_runtime.cli import run_main

    out = tmp_path / "frames"
    args = ["--env", "habitat", "--episodes", "1", "--split", "base", "--policy", "vllm"]
    args += ["--model", "tiny-vlm", "--env-option", "render_frames=true", "--out", str(out)]
    args += ["--max-text-length", "16", "--max-plan-items", "5", "--max-tokens", "300"]
    assert run_main([*args, "--no-progress", "--no-report"]) == 0
    episode = json.loads((out / "episodes.jsonl").read_text().splitlines()[0])
    steps = [json.loads(line) for line in (out / "steps.jsonl").read_text().splitlines()]
    builder = EBPromptBuilder("eb_habitat", PromptOptions(language_only=False), "base")
    actions = ActionSpace.of(load_data().action_names)
    history: list[HistoryEntry] = []
    calls = 0
    for step in steps:
        if step["usage"] is not None and step["model_text"] is not None:  # a call's first record
            _, text = builder.messages(episode["instruction"], actions, history)
            # the vision prompt (the env sent a frame), rebuilt exactly from the history
            assert step["prompt_sha256"] == prompt_sha256(text)
            assert step["usage"]["prompt_tokens"] == text_tokens(tokenizer, text) + image_tokens
            calls += 1
        if step["env_step"] is not None:
            history.append(HistoryEntry(step["action_id"], step["feedback"]))
    assert calls == episode["planner_steps"] >= 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["parse_errors"] == 0 and summary["backend"]["constrained_verified"] is True


def test_the_build_is_deterministic(tmp_path, model_dir):
    """`agent-model fetch tiny-vlm` on another machine writes the same weights."""
    import hashlib

    from agent_runtime.models import fetch
    from agent_runtime.tiny_vlm import build

    again = build(tmp_path / "again", fetch("smollm2"))
    for name in ("model.safetensors", "config.json", "tokenizer.json", "processor_config.json"):
        digest = [hashlib.sha256((d / name).read_bytes()).hexdigest() for d in (model_dir, again)]
        assert digest[0] == digest[1], name
