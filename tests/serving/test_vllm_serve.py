"""`agent-serve --policy vllm`: one in-process engine behind every route (CI's vllm-cpu stage).

The server runs as its own process, as a user starts it; the OpenAI client talks to it.
"""

from __future__ import annotations

import concurrent.futures
import json
import os
import socket
import subprocess
import sys
import time

import httpx
import jsonschema
import pytest

from tests.conftest import REPO

pytestmark = [
    pytest.mark.vllm,
    pytest.mark.filterwarnings(
        "ignore::DeprecationWarning", "ignore::ResourceWarning", "ignore::UserWarning"
    ),
]
SCHEMA = {
    "type": "object",
    "properties": {"answer": {"type": "string", "maxLength": 30}},
    "required": ["answer"],
    "additionalProperties": False,
}
# A schema whose every output is at least 120 characters: the request stays in the engine long
# enough to be seen there.
LONG = {
    "type": "object",
    "properties": {"a": {"type": "string", "minLength": 120, "maxLength": 120}},
    "required": ["a"],
    "additionalProperties": False,
}


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    port = _port()
    log = tmp_path_factory.mktemp("serve") / "agent-serve.log"
    cmd = [
        sys.executable,
        "server.py",
        "--policy",
        "vllm",
        "--model",
        "smollm2",
        "--port",
        str(port),
        "--max-model-len",
        "4096",
        "--no-access-log",
    ]
    with log.open("wb") as fh:
        proc = subprocess.Popen(
            cmd,
            cwd=REPO,
            stdout=fh,
            stderr=subprocess.STDOUT,
            env={**os.environ, "VLLM_CPU_KVCACHE_SPACE": "2"},
        )
    base = f"http://127.0.0.1:{port}"
    deadline = time.time() + 600
    try:
        while True:
            assert proc.poll() is None, log.read_text()[-3000:]
            assert time.time() < deadline, "agent-serve did not come up"
            try:
                health = httpx.get(base + "/health", timeout=2).json()
                if health.get("model_loaded"):
                    break
            except httpx.HTTPError:
                pass
            time.sleep(1)
        yield base, health
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def test_the_server_loads_the_engine_and_verifies_constrained_decoding(served):
    _, health = served
    assert health["status"] == "ok" and health["model_loaded"] is True
    assert health["constrained_verified"] is True and health["served_models"] == ["smollm2"]


def test_act_returns_a_valid_plan(served):
    base, _ = served
    body = {
        "env": "habitat",
        "instruction": "Move the apple to the sofa",
        "options": {
            "response_schema": "constrained",
            "max_text_length": 40,
            "max_plan_items": 3,
            "language_only": True,
            "n_shot": 0,
            "max_tokens": 400,
        },
    }
    r = httpx.post(base + "/act", json=body, timeout=300)
    assert r.status_code == 200, r.text
    data = r.json()
    assert data["diagnostics"]["status"] == "ok" and data["plan"]
    assert data["usage"]["prompt_tokens"] > 1000 and data["usage"]["completion_tokens"] > 0


def test_the_openai_client_gets_constrained_completions_with_and_without_stream(served):
    import openai

    base, _ = served
    client = openai.OpenAI(base_url=base + "/v1", api_key="none")
    msg = [{"role": "user", "content": "Name a colour."}]
    fmt = {"type": "json_schema", "json_schema": {"name": "answer", "schema": SCHEMA}}
    full = client.chat.completions.create(
        model="smollm2", messages=msg, max_tokens=60, response_format=fmt
    )
    jsonschema.validate(json.loads(full.choices[0].message.content), SCHEMA)
    assert full.choices[0].finish_reason == "stop"
    assert full.usage.prompt_tokens > 0 and full.usage.completion_tokens > 0
    assert full.usage.total_tokens == full.usage.prompt_tokens + full.usage.completion_tokens
    assert full.usage.prompt_tokens_details.cached_tokens is not None

    chunks = list(
        client.chat.completions.create(
            model="smollm2",
            messages=msg,
            max_tokens=60,
            response_format=fmt,
            stream=True,
            stream_options={"include_usage": True},
        )
    )
    text = "".join(c.choices[0].delta.content or "" for c in chunks if c.choices)
    jsonschema.validate(json.loads(text), SCHEMA)
    finishes = [
        c.choices[0].finish_reason for c in chunks if c.choices and c.choices[0].finish_reason
    ]
    assert finishes == ["stop"]
    assert chunks[-1].choices == [] and chunks[-1].usage.completion_tokens > 0
    assert len([c for c in chunks if c.choices and c.choices[0].delta.content]) > 1  # streamed

    cut = client.chat.completions.create(
        model="smollm2",
        messages=[{"role": "user", "content": "Tell me a long story."}],
        max_tokens=5,
    )
    assert cut.choices[0].finish_reason == "length" and cut.usage.completion_tokens == 5

    obj = client.chat.completions.create(
        model="smollm2", messages=msg, max_tokens=40, response_format={"type": "json_object"}
    )
    assert isinstance(json.loads(obj.choices[0].message.content), dict)


def _running(base: str) -> float:
    from prometheus_client.parser import text_string_to_metric_families

    text = httpx.get(base + "/metrics", timeout=10).text
    for family in text_string_to_metric_families(text):
        if family.name == "vllm:num_requests_running":
            return sum(s.value for s in family.samples)
    raise AssertionError("the engine exports no vllm:num_requests_running")


def test_four_concurrent_requests_are_in_the_engine_at_once(served):
    """Requests on different routes overlap inside the one engine (its own gauge says so)."""
    base, _ = served
    fmt = {"type": "json_schema", "json_schema": {"name": "long", "schema": LONG}}
    chat = {
        "model": "smollm2",
        "messages": [{"role": "user", "content": "Write."}],
        "max_tokens": 300,
        "response_format": fmt,
    }
    vab = {
        "env": "minecraft",
        "observation": {"text": "Your task is to get a stick in your inventory.\nVision Input: "},
        "options": {"max_tokens": 120},
    }

    def post(path, body):
        return httpx.post(base + path, json=body, timeout=600).status_code

    with concurrent.futures.ThreadPoolExecutor(4) as pool:
        futures = [pool.submit(post, "/v1/chat/completions", chat) for _ in range(3)]
        futures.append(pool.submit(post, "/vab/act", vab))
        peak = 0.0
        while not all(f.done() for f in futures):
            peak = max(peak, _running(base))
            time.sleep(0.05)
        assert [f.result() for f in futures] == [200] * 4
    assert peak >= 4, f"at most {peak} requests were running in the engine at once"
