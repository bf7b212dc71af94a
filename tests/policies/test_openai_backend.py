from __future__ import annotations

import asyncio
import json

import httpx
import pytest

from agent_runtime.envs import make_env
from agent_runtime.errors import BackendError, ConfigError
from agent_runtime.formats.eb.episode import EpisodeConfig, run_episode
from agent_runtime.policies import make_policy
from agent_runtime.policies.base import GenerationRequest
from tests.fakes.openai_server import FakeOpenAIServer

MESSAGES = [{"role": "user", "content": [{"type": "text", "text": "hi"}]}]


def generate(policy, request):
    async def go():
        try:
            return await policy.generate(request)
        finally:
            await policy.aclose()

    return asyncio.run(go())


def test_request_carries_the_harness_response_format_and_auth():
    schema = {"type": "object"}
    with FakeOpenAIServer() as srv:
        policy = make_policy("openai", model="m", base_url=srv.base_url, api_key="sk-test")
        gen = generate(policy, GenerationRequest(MESSAGES, schema, temperature=0.0, max_tokens=77))
    body = srv.requests[0]
    assert body["model"] == "m" and body["messages"] == MESSAGES and body["max_tokens"] == 77
    assert body["response_format"] == {
        "type": "json_schema",
        "json_schema": {"name": "embodied_planning", "schema": schema},
    }
    assert srv.headers[0]["Authorization"] == "Bearer sk-test"
    assert json.loads(gen.text)["executable_plan"][0]["action_id"] == 12
    assert (
        gen.usage.prompt_tokens == 100
        and gen.usage.completion_tokens == 20
        and gen.usage.cached_tokens == 64
    )


def test_retries_transient_errors_with_backoff():
    with FakeOpenAIServer(fail_first=2) as srv:
        policy = make_policy(
            "openai", model="m", base_url=srv.base_url, max_retries=3, backoff=0.01
        )
        gen = generate(policy, GenerationRequest(MESSAGES))
    assert len(srv.requests) == 3 and gen.text


def test_gives_up_after_bounded_retries():
    with FakeOpenAIServer(fail_first=10) as srv:
        policy = make_policy(
            "openai", model="m", base_url=srv.base_url, max_retries=2, backoff=0.01
        )
        with pytest.raises(BackendError, match=r"after 3 attempt\(s\)"):
            generate(policy, GenerationRequest(MESSAGES))
    assert len(srv.requests) == 3


def test_client_errors_are_not_retried():
    with FakeOpenAIServer(fail_first=5, fail_status=400) as srv:
        policy = make_policy("openai", model="m", base_url=srv.base_url, max_retries=3)
        with pytest.raises(BackendError, match="HTTP 400"):
            generate(policy, GenerationRequest(MESSAGES))
    assert len(srv.requests) == 1


def test_unreachable_server_is_a_backend_error():
    policy = make_policy(
        "openai",
        model="m",
        base_url="http://127.0.0.1:9/v1",
        max_retries=1,
        timeout=2,
        backoff=0.01,
    )
    with pytest.raises(BackendError):
        generate(policy, GenerationRequest(MESSAGES))


def test_a_reply_that_is_never_a_completion_is_a_backend_error_after_retries():
    transport = httpx.MockTransport(lambda req: httpx.Response(200, json={"choices": []}))
    from agent_runtime.policies.openai_compat import OpenAIPolicy

    policy = OpenAIPolicy("m", "http://fake/v1", transport=transport, max_retries=2, backoff=0)
    with pytest.raises(BackendError, match=r"after 3 attempt\(s\): the reply is not a chat"):
        generate(policy, GenerationRequest(MESSAGES))


def test_missing_model_or_url_is_a_clear_error():
    with pytest.raises(ConfigError, match="--model"):
        make_policy("openai", model=None, base_url="http://x")
    with pytest.raises(ConfigError, match="--base-url"):
        make_policy("openai", model="m", base_url=None)


def test_an_episode_through_the_fake_server():
    replies = iter(
        [
            "```json\n"
            + json.dumps(
                {
                    "executable_plan": [
                        {"action_id": 12, "action_name": "navigate to the sofa"},
                        {"action_id": 48, "action_name": "pick up the wrench"},
                    ]
                }
            )
            + "\n```",
            json.dumps(
                {
                    "executable_plan": [
                        {
                            "action_id": 11,
                            "action_name": "navigate to the left counter in the kitchen",
                        },
                        {
                            "action_id": 55,
                            "action_name": "place at the left counter in the kitchen",
                        },
                    ]
                }
            ),
        ]
    )
    with FakeOpenAIServer(reply=lambda body: next(replies)) as srv:
        policy = make_policy("openai", model="m", base_url=srv.base_url)

        async def go():
            try:
                return await run_episode(
                    make_env("habitat"),
                    policy,
                    "base/0",
                    EpisodeConfig(schema="constrained", repair=True),
                )
            finally:
                await policy.aclose()

        result = asyncio.run(go())
    assert result.record.success and result.record.planner_steps == 2
    assert result.steps[0].repairs == ["code_fence"] and result.steps[0].repair_rescue
    assert result.record.repair_rescues == 1  # the harness would have rejected the fenced plan
    assert result.record.usage.prompt_tokens == 200
    rf = srv.requests[0]["response_format"]["json_schema"]["schema"]
    assert rf["properties"]["executable_plan"]["maxItems"] == 20
    assert srv.requests[1]["messages"][0]["content"][0]["text"].count("Step 1, action id 48") == 1
