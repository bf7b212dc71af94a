"""Several engine replicas behind one `openai` policy: episode affinity, balancing by
outstanding requests, unhealthy replicas out and back, the retry policy kept per call, the
`--base-url` list (repeated or a file) for agent-run and agent-serve."""

from __future__ import annotations

import asyncio
import json
import socket
import time

import pytest
from fastapi.testclient import TestClient

from agent_runtime.actions import ActionSpace
from agent_runtime.cli import parse_run_options, run_main
from agent_runtime.errors import BackendAuthError, BackendError, ConfigError
from agent_runtime.options import ServeOptions
from agent_runtime.policies import make_policy
from agent_runtime.policies.base import GenerationRequest, PolicyContext
from agent_runtime.policies.openai_compat import OpenAIPolicy
from agent_runtime.policies.replicas import ReplicaPool
from server import create_app, settings_from_options
from tests.fakes.openai_server import FakeOpenAIServer


def request(episode: str | None, call: int, affinity: bool = True) -> GenerationRequest:
    text = f"episode {episode} call {call}"
    context = None
    if episode is not None:
        context = PolicyContext(episode, "", ActionSpace(("a",)), (), call, True, affinity=affinity)
    return GenerationRequest([{"role": "user", "content": text}], context=context)


def episodes_seen(server: FakeOpenAIServer) -> list[str]:
    return [b["messages"][0]["content"].split()[1] for b in server.requests]


def pool(*urls: str, **options) -> ReplicaPool:
    options.setdefault("backoff", 0.01)
    options.setdefault("recheck_s", 0.05)
    return ReplicaPool("fake", list(urls), **options)


def free_port() -> int:
    """A loopback port nothing listens on."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def episode(p: ReplicaPool, name: str, calls: int) -> None:
    for k in range(calls):
        await p.generate(request(name, k))
    await p.end_episode(name)


def test_one_url_is_the_plain_policy_several_a_pool():
    one = make_policy("openai", model="m", base_url="http://127.0.0.1:1/v1")
    assert isinstance(one, OpenAIPolicy)
    also_one = make_policy("openai", model="m", base_url=["http://127.0.0.1:1/v1"])
    assert isinstance(also_one, OpenAIPolicy)
    many = make_policy("openai", model="m", base_url=["http://127.0.0.1:1/v1", "http://h:2/v1"])
    assert isinstance(many, ReplicaPool) and len(many.replicas) == 2
    with pytest.raises(ConfigError, match="more than once"):
        make_policy("openai", model="m", base_url=["http://h:2/v1", "http://h:2/v1/"])
    with pytest.raises(ConfigError, match="--base-url"):
        make_policy("openai", model="m", base_url=[])
    for p in (one, also_one, many):
        asyncio.run(p.aclose())


def test_episodes_stick_to_a_replica_and_new_ones_go_where_load_is_low():
    """Two servers, 10 ms and 80 ms: episodes are started as others end (4 at a time), so the
    fast replica, which frees up sooner, is given more of them; no episode is split."""
    with FakeOpenAIServer(delay=0.01) as fast, FakeOpenAIServer(delay=0.08) as slow:

        async def go() -> ReplicaPool:
            p = pool(fast.base_url, slow.base_url)
            await p.start()
            gate = asyncio.Semaphore(4)

            async def one(k: int) -> None:
                async with gate:
                    await episode(p, f"ep{k}", 5)

            await asyncio.gather(*(one(k) for k in range(24)))
            await p.aclose()
            return p

        p = asyncio.run(go())
        on_fast, on_slow = set(episodes_seen(fast)), set(episodes_seen(slow))
        assert not on_fast & on_slow  # every call of an episode on one replica
        assert len(on_fast | on_slow) == 24
        assert len(fast.requests) + len(slow.requests) == 24 * 5
        assert len(fast.requests) > 2 * len(slow.requests) > 0
        described = p.describe()["replicas"]
        assert [r["requests"] for r in described] == [len(fast.requests), len(slow.requests)]


def test_calls_of_no_episode_are_balanced_per_call():
    with FakeOpenAIServer() as a, FakeOpenAIServer() as b:

        async def go() -> None:
            p = pool(a.base_url, b.base_url)
            for k in range(6):
                await p.generate(request("chat", k, affinity=False))
            for k in range(4):
                await p.generate(request(None, k))
            await p.aclose()

        asyncio.run(go())
        assert len(a.requests) == len(b.requests) == 5


def test_an_unhealthy_replica_is_taken_out_and_comes_back():
    with FakeOpenAIServer() as a, FakeOpenAIServer() as b:

        async def go() -> None:
            p = pool(a.base_url, b.base_url)
            await p.start()
            await p.generate(request("e1", 0))
            assert p.replica_of("e1") == a.base_url
            a.down = True  # replica A goes away mid-episode
            await p.generate(request("e1", 1))  # the retry of this call goes to B
            assert p.replica_of("e1") == b.base_url and not p.replicas[0].healthy
            await p.generate(request("e1", 2))
            assert episodes_seen(b) == ["e1", "e1"]
            await asyncio.sleep(0.3)  # its probes fail: still out
            assert not p.replicas[0].healthy
            a.down = False
            deadline = time.monotonic() + 10
            while not p.replicas[0].healthy and time.monotonic() < deadline:
                await asyncio.sleep(0.05)
            assert p.replicas[0].healthy
            await p.generate(request("e1", 3))  # e1 stays where it moved
            await p.generate(request("e2", 0))  # a new episode: the idle replica
            assert p.replica_of("e1") == b.base_url and p.replica_of("e2") == a.base_url
            assert episodes_seen(a) == ["e1", "e2"]
            assert p.describe()["replicas"][0]["failures"] >= 1
            await p.aclose()

        asyncio.run(go())


@pytest.mark.slow
def test_5xx_takes_a_replica_out_429_does_not():
    with (
        FakeOpenAIServer(faults=lambda n: "503" if n == 2 else "ok") as a,
        FakeOpenAIServer(faults=lambda n: "429" if n == 1 else "ok") as b,
    ):

        async def go() -> ReplicaPool:
            p = pool(a.base_url, b.base_url, recheck_s=30)
            await p.generate(request("x", 0))  # -> a
            await p.generate(request("y", 0))  # -> b: 429 (Retry-After 1), retried on b
            assert p.replica_of("y") == b.base_url and p.replicas[1].healthy
            await p.generate(request("x", 1))  # a: 503 -> a out, retried on b
            assert not p.replicas[0].healthy and p.replica_of("x") == b.base_url
            await p.aclose()
            return p

        asyncio.run(go())
        assert episodes_seen(a) == ["x", "x"] and episodes_seen(b) == ["y", "y", "x"]
        assert b.played[:2] == ["429", "ok"]


def test_start_takes_unreachable_replicas_out_and_fails_when_none_is_up():
    dead = f"http://127.0.0.1:{free_port()}/v1"
    with FakeOpenAIServer() as a:

        async def go() -> None:
            p = pool(a.base_url, dead, recheck_s=30)
            await p.start()
            assert [r.healthy for r in p.replicas] == [True, False]
            for k in range(3):
                await p.generate(request(f"e{k}", 0))
            await p.aclose()

        asyncio.run(go())
        assert len(a.requests) == 3

    async def none_up() -> None:
        p = pool(dead, f"http://127.0.0.1:{free_port()}/v1")
        try:
            await p.start()
        finally:
            await p.aclose()

    with pytest.raises(BackendError, match="no engine replica is reachable"):
        asyncio.run(none_up())


def test_a_refused_key_is_fatal_at_start_and_per_call():
    with FakeOpenAIServer() as a, FakeOpenAIServer(api_key="right") as b:

        async def start() -> None:
            p = pool(a.base_url, b.base_url, api_key="wrong")
            try:
                await p.start()
            finally:
                await p.aclose()

        with pytest.raises(BackendAuthError):
            asyncio.run(start())

        async def call() -> None:
            p = pool(b.base_url, a.base_url, api_key="wrong", max_retries=5)
            try:
                await p.generate(request("e", 0))
            finally:
                await p.aclose()

        with pytest.raises(BackendAuthError):
            asyncio.run(call())
        assert len(b.requests) == 1 and not a.requests  # not retried, not moved


def test_every_replica_failing_ends_the_call_within_its_retries():
    dead = [f"http://127.0.0.1:{free_port()}/v1" for _ in range(2)]

    async def go() -> None:
        p = pool(*dead, max_retries=3, recheck_s=30)
        try:
            await p.generate(request("e", 0))
        finally:
            await p.aclose()

    with pytest.raises(BackendError, match="after 4 attempt"):
        asyncio.run(go())


# -- options and commands -----------------------------------------------------------------------
def test_base_url_repeated_or_from_a_file(tmp_path):
    o = parse_run_options(["--base-url", "http://a:1/v1", "--base-url", "http://b:2/v1"])
    assert o.base_url == ["http://a:1/v1", "http://b:2/v1"]
    urls = tmp_path / "replicas.txt"
    urls.write_text("# two engines\nhttp://a:1/v1\n\nhttp://c:3/v1  # second\n")
    o = parse_run_options(["--base-url", str(urls), "--base-url", "http://b:2/v1"])
    assert o.base_url == ["http://a:1/v1", "http://c:3/v1", "http://b:2/v1"]
    one = parse_run_options(["--policy", "openai", "--model", "m", "--base-url", "http://a:1/v1"])
    assert one.policy_kwargs()["base_url"] == "http://a:1/v1"  # one URL: the plain policy
    for bad, message in [
        (["--base-url", str(tmp_path / "missing.txt")], "neither an http"),
        (["--base-url", "http://a:1/v1", "--base-url", "http://a:1/v1/"], "more than once"),
    ]:
        with pytest.raises(ConfigError, match=message):
            parse_run_options(bad)
    (tmp_path / "bad.txt").write_text("a:1/v1\n")
    with pytest.raises(ConfigError, match="not an http"):
        parse_run_options(["--base-url", str(tmp_path / "bad.txt")])


def test_a_run_recorded_with_one_base_url_string_still_resumes(tmp_path):
    from agent_runtime.options import RunOptions

    assert RunOptions.model_validate({"base_url": "http://a:1/v1"}).base_url == ["http://a:1/v1"]
    assert RunOptions.model_validate({"base_url": None}).base_url == []


def test_agent_run_over_two_replicas(tmp_path):
    with FakeOpenAIServer() as a, FakeOpenAIServer(delay=0.02) as b:
        out = tmp_path / "run"
        code = run_main(
            [
                "--policy", "openai", "--model", "fake", "--episodes", "8",
                "--concurrency", "4", "--base-url", a.base_url, "--base-url", b.base_url,
                "--out", str(out), "--no-progress", "--no-report",
            ]
        )  # fmt: skip
        assert code == 0
        summary = json.loads((out / "summary.json").read_text())
        replicas = summary["backend"]["replicas"]
        assert [r["url"] for r in replicas] == [a.base_url, b.base_url]
        assert [r["requests"] for r in replicas] == [len(a.requests), len(b.requests)]
        assert a.requests and b.requests
        config = json.loads((out / "config.json").read_text())
        assert config["options"]["base_url"] == [a.base_url, b.base_url]


def test_agent_serve_gets_the_same_upstream_list():
    """`agent-serve --policy openai` over two upstreams: chat calls (no episode) are balanced
    per call; a session's calls stay on one upstream."""
    with FakeOpenAIServer() as a, FakeOpenAIServer() as b:
        options = ServeOptions(
            policy="openai", model="fake", base_url=[a.base_url, b.base_url], access_log=False
        )
        app = create_app(settings_from_options(options))
        with TestClient(app) as c:
            chat = {"model": "fake", "messages": [{"role": "user", "content": "hello"}]}
            for _ in range(4):
                assert c.post("/v1/chat/completions", json=chat).status_code == 200
            assert len(a.requests) == len(b.requests) == 2
            sid = c.post(
                "/sessions", json={"env": "habitat", "instruction": "Move the apple"}
            ).json()["session_id"]
            before = len(a.requests), len(b.requests)
            for _ in range(3):
                assert c.post(f"/sessions/{sid}/act", json={}).status_code == 200
            grew = (len(a.requests) - before[0], len(b.requests) - before[1])
            assert sorted(grew) == [0, 3]


def test_with_every_replica_out_calls_still_go_and_an_answer_brings_one_back():
    with FakeOpenAIServer() as a, FakeOpenAIServer() as b:

        async def go() -> ReplicaPool:
            p = pool(a.base_url, b.base_url, recheck_s=30)
            p._take_out(0, "test")
            p._take_out(1, "test")
            await p.generate(request("e", 0))
            await p.aclose()
            return p

        p = asyncio.run(go())
        assert sorted(r.healthy for r in p.replicas) == [False, True]
        assert len(a.requests) + len(b.requests) == 1
