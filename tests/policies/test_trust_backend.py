"""Backend faults: one retry policy, start-up probes, nothing executed lost, honest exit codes."""

from __future__ import annotations

import asyncio
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from agent_runtime.cli import run_main
from agent_runtime.errors import BackendAuthError, BackendError, BackendTimeout, InvalidReply
from agent_runtime.policies import make_policy
from agent_runtime.policies.base import GenerationRequest
from agent_runtime.policies.http_retry import RetryPolicy, request_with_retries, retry_after
from agent_runtime.policies.openai_compat import completion
from tests.conftest import REPO, read_jsonl
from tests.fakes.openai_server import FAULTS, NAV_SOFA_PLAN, FakeOpenAIServer

MESSAGES = [{"role": "user", "content": [{"type": "text", "text": "hi"}]}]
OK_BODY = {
    "id": "x",
    "object": "chat.completion",
    "choices": [{"index": 0, "message": {"role": "assistant", "content": "hello"}}],
}


def _run(coro):
    return asyncio.run(coro)


def _generate(policy, request=None):
    async def go():
        try:
            return await policy.generate(request or GenerationRequest(MESSAGES))
        finally:
            await policy.aclose()

    return _run(go())


# -- the retry policy --------------------------------------------------------------------------
@pytest.mark.parametrize("fault", [f for f in FAULTS if f != "401"])
def test_every_transient_fault_is_retried_then_the_call_succeeds(fault):
    with FakeOpenAIServer(faults=lambda n: fault if n == 1 else "ok", hang_s=3) as srv:
        policy = make_policy(
            "openai", model="m", base_url=srv.base_url, timeout=1, max_retries=3, backoff=0.01
        )
        gen = _generate(policy)
    assert json.loads(gen.text) == json.loads(NAV_SOFA_PLAN)
    assert srv.played[:2] == [fault, "ok"]


def test_a_refused_key_is_not_retried():
    with FakeOpenAIServer(api_key="right") as srv:
        policy = make_policy("openai", model="m", base_url=srv.base_url, api_key="wrong")
        with pytest.raises(BackendAuthError, match="refused the credentials"):
            _generate(policy)
    assert len(srv.requests) == 1


def test_garbage_text_in_a_valid_completion_is_the_models_answer():
    with FakeOpenAIServer(reply=lambda body: "}}not json{{") as srv:
        gen = _generate(make_policy("openai", model="m", base_url=srv.base_url))
    assert gen.text == "}}not json{{" and len(srv.requests) == 1


def test_bodies_that_are_not_completions_raise_invalid_reply():
    for body in (b'{"choices": [{"mess', b'{"choices": []}', b"[]", b'{"choices": [{}]}'):
        with pytest.raises(InvalidReply):
            completion(httpx.Response(200, content=body))
    assert completion(httpx.Response(200, json=OK_BODY)).text == "hello"


def test_backoff_is_capped_full_jitter():
    policy = RetryPolicy(base_delay=0.5, max_delay=4.0)
    rng = random.Random(0)
    draws = [[policy.backoff(n, rng) for _ in range(200)] for n in range(8)]
    for n, values in enumerate(draws):
        ceiling = min(4.0, 0.5 * 2**n)
        assert all(0.0 <= v <= ceiling for v in values)
        assert max(values) > 0.8 * ceiling and min(values) < 0.2 * ceiling  # jitter spans it


def test_retry_after_is_honoured_and_parsed_in_both_forms():
    assert retry_after(httpx.Response(429, headers={"Retry-After": "7"})) == 7.0
    date = "Wed, 21 Oct 2015 07:28:10 GMT"
    assert retry_after(httpx.Response(429, headers={"Retry-After": date}), now=1445412480) == 10.0
    calls, sleeps = [], []

    def handler(request):
        calls.append(request)
        if len(calls) < 3:
            return httpx.Response(429, headers={"Retry-After": "2"}, json={"error": {}})
        return httpx.Response(200, json=OK_BODY)

    async def sleep(seconds):
        sleeps.append(seconds)

    async def go():
        async with httpx.AsyncClient(
            base_url="http://x/", transport=httpx.MockTransport(handler)
        ) as client:
            return await request_with_retries(
                client,
                "POST",
                "chat/completions",
                json={},
                retry=RetryPolicy(max_retries=5, base_delay=0.01, deadline=60),
                parse=completion,
                sleep=sleep,
            )

    assert _run(go()).text == "hello"
    assert len(calls) == 3 and sleeps == [2.0, 2.0]


def test_the_call_deadline_bounds_many_retries_against_a_dead_server():
    """--max-retries 12 against nothing listening: bounded by the deadline, not 0.5*2^n."""
    policy = make_policy(
        "openai",
        model="m",
        base_url="http://127.0.0.1:9/v1",
        max_retries=12,
        deadline=2.0,
        timeout=1,
    )
    start = time.monotonic()
    with pytest.raises(BackendError, match="deadline|failed after"):
        _generate(policy)
    assert time.monotonic() - start < 4.0


def test_a_hanging_backend_is_a_timeout_within_the_deadline():
    with FakeOpenAIServer(faults=lambda n: "hang", hang_s=5) as srv:
        policy = make_policy(
            "openai", model="m", base_url=srv.base_url, timeout=0.5, max_retries=1, backoff=0.01
        )
        start = time.monotonic()
        with pytest.raises(BackendTimeout):
            _generate(policy)
    assert time.monotonic() - start < 3.0


# -- start-up probe -----------------------------------------------------------------------------
def _cli(*args: str) -> list[str]:
    return [
        sys.executable,
        "-c",
        "import sys; from agent_runtime.cli import run_main; sys.exit(run_main(sys.argv[1:]))",
        *args,
        "--no-progress",
    ]


def test_an_unreachable_backend_fails_in_seconds_with_one_line(tmp_path):
    out = tmp_path / "run"
    start = time.monotonic()
    proc = subprocess.run(
        _cli(
            "--policy",
            "openai",
            "--model",
            "m",
            "--base-url",
            "http://127.0.0.1:9/v1",
            "--out",
            str(out),
        ),
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("agent-run: error: the backend is not usable")
    assert "cannot reach http://127.0.0.1:9/v1" in lines[0]
    assert time.monotonic() - start < 30 and not out.exists()


def test_a_wrong_key_fails_before_any_episode(tmp_path, capsys):
    with FakeOpenAIServer(api_key="right") as srv:
        rc = run_main(
            [
                "--policy",
                "openai",
                "--model",
                "m",
                "--base-url",
                srv.base_url,
                "--api-key",
                "wrong",
                "--out",
                str(tmp_path / "r"),
                "--no-progress",
            ]
        )
    assert rc == 2 and "refused the credentials" in capsys.readouterr().err
    assert not srv.requests  # no chat call was made


def test_a_model_the_server_does_not_serve_fails_before_any_episode(tmp_path, capsys):
    with FakeOpenAIServer(models=("infuser-7b",)) as srv:
        rc = run_main(
            [
                "--policy",
                "openai",
                "--model",
                "infuser-8b",
                "--base-url",
                srv.base_url,
                "--out",
                str(tmp_path / "r"),
                "--no-progress",
            ]
        )
    err = capsys.readouterr().err
    assert rc == 2 and "does not serve model 'infuser-8b'" in err and "infuser-7b" in err


def test_a_key_refused_mid_run_stops_new_episodes_and_exits_1(tmp_path, capsys):
    """The probe passes (GET /models is open), the chat route then refuses: no run of 20
    episodes through retries; the first refusal stops new episodes."""
    with FakeOpenAIServer(faults=lambda n: "401") as srv:
        rc = run_main(
            [
                "--policy",
                "openai",
                "--model",
                "m",
                "--base-url",
                srv.base_url,
                "--episodes",
                "20",
                "--concurrency",
                "1",
                "--out",
                str(tmp_path / "r"),
                "--no-progress",
                "--no-report",
            ]
        )
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(srv.requests) == 1
    assert "1 of 20 episodes ended on an error" in err[-1] and "19 were not started" in err[-1]
    assert "agent-run --resume --out" in err[-1]


# -- a run against a flaky backend ---------------------------------------------------------------
@pytest.mark.slow
def test_ten_habitat_episodes_finish_against_a_server_that_misbehaves_in_every_way(tmp_path):
    """500, 429, a hang, cut-off JSON, empty choices and dropped connections, interleaved with
    good answers: every episode finishes and the exit code is 0."""
    cycle = [
        "500",
        "ok",
        "429",
        "ok",
        "hang",
        "ok",
        "truncated",
        "ok",
        "empty_choices",
        "ok",
        "close",
        "ok",
        "503",
    ]
    # 30 navigations: one usable answer runs an episode to its 30-step limit.
    plan = json.dumps({"executable_plan": [{"action_id": 12, "action_name": "x"}] * 30})
    with FakeOpenAIServer(
        faults=lambda n: cycle[(n - 1) % len(cycle)], reply=lambda body: plan, hang_s=2
    ) as srv:
        out = tmp_path / "flaky"
        rc = run_main(
            [
                "--episodes",
                "10",
                "--policy",
                "openai",
                "--model",
                "m",
                "--base-url",
                srv.base_url,
                "--timeout",
                "1",
                "--max-retries",
                "4",
                "--out",
                str(out),
                "--no-progress",
                "--no-report",
                "--concurrency",
                "3",
            ]
        )
    assert rc == 0
    assert set(FAULTS) - {"401"} <= set(srv.played)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"] == 10 and summary["episode_errors"] == 0 and summary["complete"]
    assert read_jsonl(out / "errors.jsonl") == []


# -- the backend dies mid-run (for real) --------------------------------------------------------
def _start_fake_server(
    tmp_path: Path, name: str, delay: float = 0.05
) -> tuple[subprocess.Popen, str]:
    port_file = tmp_path / f"{name}.port"
    proc = subprocess.Popen(
        [sys.executable, "-m", "tests.fakes.openai_server", str(port_file), str(delay), "300"],
        cwd=REPO,
    )
    deadline = time.time() + 30
    while not port_file.exists() or not port_file.read_text().strip():
        assert time.time() < deadline and proc.poll() is None
        time.sleep(0.05)
    return proc, f"http://127.0.0.1:{port_file.read_text().strip()}/v1"


@pytest.mark.slow
def test_killing_the_backend_mid_run_loses_nothing_and_resume_finishes(tmp_path):
    server, url = _start_fake_server(tmp_path, "first")
    out = tmp_path / "run"
    args = [
        "--episodes",
        "12",
        "--split",
        "base",
        "--policy",
        "openai",
        "--model",
        "fake",
        "--concurrency",
        "2",
        "--max-retries",
        "1",
        "--call-deadline",
        "3",
        "--out",
        str(out),
    ]
    run = subprocess.Popen(
        _cli(*args, "--base-url", url),
        cwd=REPO,
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        deadline = time.time() + 60
        while time.time() < deadline:
            path = out / "episodes.jsonl"
            if path.exists() and len(path.read_text().splitlines()) >= 3:
                break
            time.sleep(0.02)
        os.kill(server.pid, signal.SIGKILL)
        server.wait()
        stdout, stderr = run.communicate(timeout=120)
    finally:
        run.kill()
    assert run.returncode == 1, stderr
    last = stderr.strip().splitlines()[-1]
    assert "ended on an error" in last and f"agent-run --resume --out {out}" in last
    finished = read_jsonl(out / "episodes.jsonl")
    errors = read_jsonl(out / "errors.jsonl")
    steps = read_jsonl(out / "steps.jsonl")
    assert 3 <= len(finished) < 12 and errors
    assert all(e["error"] and e["attempt"] == 1 for e in errors)
    # The errored episodes' executed steps are kept, marked unfinished.
    unfinished = [s for s in steps if s.get("unfinished")]
    assert {s["episode_id"] for s in unfinished} <= {e["episode_id"] for e in errors}
    executed = sum(e["executed_steps"] for e in errors)
    assert executed == sum(1 for s in unfinished if s["env_step"] is not None)
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["complete"] and summary["episode_errors"] == len(errors)
    assert "Incomplete runs" in (out / "report.html").read_text()

    server2, url2 = _start_fake_server(tmp_path, "second")
    try:
        resumed = subprocess.run(
            _cli(*args, "--base-url", url2, "--resume"),
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        server2.kill()
        server2.wait()
    assert resumed.returncode == 0, resumed.stderr
    ids = [e["episode_id"] for e in read_jsonl(out / "episodes.jsonl")]
    assert sorted(ids) == sorted(f"base/{i}" for i in range(12))
    from agent_runtime.report import load_run

    run_view = load_run(out)
    keys = [
        (s["episode_id"], s["planner_step"], s.get("plan_index"), s.get("env_step"))
        for s in run_view.steps
    ]
    assert len(keys) == len(set(keys))  # no step counted twice
    assert all(not s.get("unfinished") for s in run_view.steps)
    assert sum(e.num_steps for e in run_view.episodes) == sum(
        1 for s in run_view.steps if s.get("env_step") is not None
    )
    assert not run_view.errors
    rerun = [
        e
        for e in read_jsonl(out / "episodes.jsonl")
        if e["episode_id"] in {x["episode_id"] for x in errors}
    ]
    assert rerun and all(e["attempt"] == 2 for e in rerun)
