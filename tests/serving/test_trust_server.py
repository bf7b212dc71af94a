"""The policy server cannot be frozen or broken by one request."""

from __future__ import annotations

import asyncio
import http.client
import json
import threading
import time
from urllib.parse import urlparse

import httpx
import pytest
from fastapi.testclient import TestClient

from agent_runtime.policies.base import Generation
from agent_runtime.policies.random_policy import RandomPolicy
from server import ServerSettings, create_app
from tests.fakes.live_server import serve

INSTR = "Move the apple to the sofa"


class Slow:
    name = "slow"

    def __init__(self, seconds: float) -> None:
        self.seconds = seconds

    async def generate(self, request):
        await asyncio.sleep(self.seconds)
        return await RandomPolicy().generate(request)

    async def aclose(self):
        return None


class Crashing:
    name = "crashing"

    async def generate(self, request):
        raise RuntimeError("a bug in a policy")

    async def aclose(self):
        return None


def client(policy=None, **settings) -> TestClient:
    settings.setdefault("access_log", False)
    return TestClient(create_app(ServerSettings(**settings), policy=policy or RandomPolicy()))


@pytest.mark.parametrize("env", ["minecraft", "omnigibson", "minecraft-real", "omnigibson-real"])
def test_vab_envs_on_eb_routes_get_422_naming_the_vab_route(env):
    with client() as c:
        for path in ("/act", "/sessions"):
            start = time.monotonic()
            r = c.post(path, json={"env": env, "instruction": INSTR})
            assert r.status_code == 422, r.text
            assert "POST /vab/act" in r.json()["error"]["message"]
            assert time.monotonic() - start < 2.0  # no simulator was built


def test_a_real_eb_env_without_actions_is_refused_without_building_it():
    with client() as c:
        start = time.monotonic()
        r = c.post("/act", json={"env": "habitat-real", "instruction": INSTR})
        assert r.status_code == 422 and "never starts one" in r.json()["error"]["message"]
        assert time.monotonic() - start < 2.0
        ok = c.post(
            "/act",
            json={
                "env": "habitat-real",
                "instruction": INSTR,
                "actions": ["navigate to the sofa", "pick up the apple"],
            },
        )
        assert ok.status_code == 200


@pytest.mark.slow
def test_health_answers_while_model_requests_are_in_flight():
    app = create_app(ServerSettings(access_log=False), policy=Slow(2.0))
    with serve(app) as base:
        results = {}

        def act():
            results["act"] = httpx.post(
                f"{base}/act", json={"env": "habitat", "instruction": INSTR}, timeout=30
            ).status_code

        threads = [threading.Thread(target=act) for _ in range(4)]
        for t in threads:
            t.start()
        time.sleep(0.3)
        start = time.monotonic()
        health = httpx.get(f"{base}/health", timeout=5)
        assert health.status_code == 200 and health.json()["model_loaded"] is True
        assert time.monotonic() - start < 0.5
        for t in threads:
            t.join()
        assert results["act"] == 200


def test_the_connection_stays_usable_after_any_error_response():
    """500 (a policy bug), 422, 404, 413, 401: the same keep-alive connection then serves the
    next request."""
    app = create_app(
        ServerSettings(access_log=False, api_key="k", max_body_bytes=4096), policy=Crashing()
    )
    with serve(app) as base:
        url = urlparse(base)
        conn = http.client.HTTPConnection(url.hostname, url.port, timeout=10)
        headers = {"Authorization": "Bearer k", "Content-Type": "application/json"}
        body = json.dumps({"env": "habitat", "instruction": INSTR, "actions": ["a", "b"]})
        cases = [
            ("POST", "/act", body, headers, 500),
            ("POST", "/act", "{not json", headers, 422),
            ("GET", "/sessions/nope", None, headers, 404),
            ("POST", "/act", "x" * 10_000, headers, 413),
            ("POST", "/act", body, {"Content-Type": "application/json"}, 401),
            ("GET", "/health", None, {}, 200),
        ]
        for method, path, payload, hdrs, status in cases:
            conn.request(method, path, body=payload, headers=hdrs)
            response = conn.getresponse()
            data = response.read()
            assert response.status == status, (path, status, data)
            if status != 200:
                assert json.loads(data)["error"]["code"] == status
        sock = conn.sock
        conn.request("GET", "/health")
        assert conn.getresponse().status == 200 and conn.sock is sock  # never reconnected
        conn.close()


def test_auth_scheme_is_case_insensitive_and_comes_before_validation():
    with client(api_key="k") as c:
        ok = {"env": "habitat", "instruction": INSTR}
        for scheme in ("Bearer", "bearer", "BEARER"):
            assert (
                c.post("/act", json=ok, headers={"Authorization": f"{scheme} k"}).status_code == 200
            )
        assert c.post("/act", json=ok, headers={"Authorization": "Basic k"}).status_code == 401
        # invalid JSON without a key: 401, not 422
        r = c.post("/act", content=b"{bad", headers={"Content-Type": "application/json"})
        assert r.status_code == 401
        for path in ("/docs", "/openapi.json", "/redoc", "/metrics", "/v1/models"):
            assert c.get(path).status_code == 401, path
            assert c.get(path, headers={"Authorization": "Bearer k"}).status_code == 200, path
        assert c.get("/health").status_code == 200


def test_sessions_are_bounded_by_bytes():
    limit = 2 * 2**20
    with client(max_session_bytes=limit) as c:
        made, refused = 0, None
        for _ in range(40):
            r = c.post("/sessions", json={"env": "habitat", "instruction": "x" * 200_000})
            if r.status_code != 201:
                refused = r
                break
            made += 1
        assert refused is not None and refused.status_code == 429
        assert "session store is full" in refused.json()["error"]["message"]
        assert 8 <= made <= 10
        held = c.get("/health").json()["session_bytes"]
        assert made * 200_000 <= held <= limit


def test_429s_are_labelled_with_their_route_and_vab_routes_count_too():
    from prometheus_client.parser import text_string_to_metric_families

    with client(max_concurrency=0) as c:
        assert c.post("/act", json={"env": "habitat", "instruction": INSTR}).status_code == 429
        vab = {"env": "minecraft", "observation": {"text": "x"}}
        assert c.post("/vab/act", json=vab).status_code == 429
        text = c.get("/metrics").text
    samples = {
        (s.labels.get("route"), s.labels.get("status"))
        for f in text_string_to_metric_families(text)
        if f.name == "agent_runtime_http_requests"
        for s in f.samples
    }
    assert ("/act", "429") in samples and ("/vab/act", "429") in samples
    assert not any(route == "unmatched" for route, _ in samples)


def test_a_retried_session_call_appends_the_executed_actions_once():
    with client() as c:
        sid = c.post("/sessions", json={"env": "habitat", "instruction": INSTR}).json()[
            "session_id"
        ]
        body = {"executed": [{"action_id": 12, "feedback": "Last action executed successfully."}]}
        key = {"Idempotency-Key": "call-1"}
        first = c.post(f"/sessions/{sid}/act", json=body, headers=key).json()
        again = c.post(f"/sessions/{sid}/act", json=body, headers=key).json()
        view = c.get(f"/sessions/{sid}").json()
    assert first == again
    assert len(view["history"]) == 1 and len(view["calls"]) == 1


def test_the_remote_policy_retry_after_a_timeout_does_not_duplicate_history():
    """The first attempt reaches the server and is executed there, but its answer is lost
    (a client-side timeout); the retry carries the same Idempotency-Key."""
    from agent_runtime.actions import ActionSpace
    from agent_runtime.formats.eb.prompting import HistoryEntry
    from agent_runtime.policies.base import GenerationRequest, PolicyContext
    from agent_runtime.policies.remote import RemotePolicy

    app = create_app(ServerSettings(access_log=False), policy=RandomPolicy())
    with TestClient(app) as c:
        lost = {"n": 0}

        class LossyTransport(httpx.AsyncBaseTransport):
            async def handle_async_request(self, request):
                response = c.request(
                    request.method,
                    request.url.path,
                    content=request.content,
                    headers=dict(request.headers),
                )
                if request.url.path.endswith("/act") and lost["n"] == 0:
                    lost["n"] += 1
                    raise httpx.ReadTimeout("the answer was lost", request=request)
                return httpx.Response(
                    response.status_code, headers=response.headers, content=response.content
                )

        actions = ActionSpace.of(["navigate to the sofa", "pick up the apple"])
        policy = RemotePolicy("http://srv", env="habitat", transport=LossyTransport(), backoff=0.0)

        async def go():
            history = (HistoryEntry(0, "Last action executed successfully."),)
            ctx = PolicyContext("ep-1", INSTR, actions, history, 0, True)
            gen = await policy.generate(GenerationRequest([], context=ctx))
            await policy.aclose()
            return gen

        gen = asyncio.run(go())
        sessions = list(app.state.service.sessions.values())
    assert isinstance(gen, Generation) and lost["n"] == 1
    assert len(sessions) == 1 and len(sessions[0].history) == 1 and len(sessions[0].calls) == 1
