from __future__ import annotations

import asyncio
import base64
import hashlib
import json

import httpx
import pytest
from fastapi.testclient import TestClient

from agent_runtime.errors import BackendError, BackendTimeout
from agent_runtime.formats.eb.prompting import EBPromptBuilder, HistoryEntry, PromptOptions
from agent_runtime.policies.base import GenerationRequest
from agent_runtime.policies.random_policy import RandomPolicy
from server import ServerSettings, create_app
from tests.conftest import REPO
from tests.fakes.live_server import serve

INSTR = "Move the apple to the sofa"
PNG = base64.b64encode(b"\x89PNG\r\n\x1a\n" + b"\0" * 64).decode()


class Recording:
    """Wraps a policy and keeps the requests it saw."""

    def __init__(self, inner=None, delay: float = 0.0):
        self.inner = inner or RandomPolicy()
        self.name = "random"
        self.delay = delay
        self.requests: list[GenerationRequest] = []

    async def generate(self, request):
        self.requests.append(request)
        if self.delay:
            await asyncio.sleep(self.delay)
        return await self.inner.generate(request)

    async def aclose(self):
        return None


class Failing:
    name = "failing"

    def __init__(self, exc: Exception):
        self.exc = exc

    async def generate(self, request):
        raise self.exc

    async def aclose(self):
        return None


def client(policy=None, **settings) -> TestClient:
    settings.setdefault("access_log", False)
    return TestClient(create_app(ServerSettings(**settings), policy=policy or Recording()))


def sha(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def test_act_renders_the_agent_prompt_and_returns_a_valid_plan(habitat_actions):
    history = [{"action_id": 12, "feedback": "Last action executed successfully."}]
    with client() as c:
        r = c.post("/act", json={"env": "habitat", "instruction": INSTR, "history": history})
        assert r.status_code == 200, r.text
        body = r.json()
        expected = EBPromptBuilder(options=PromptOptions(language_only=True)).render_text(
            INSTR, habitat_actions, [HistoryEntry(12, "Last action executed successfully.")]
        )
        assert body["diagnostics"]["prompt_sha256"] == sha(expected)
        assert body["plan"] and all(
            habitat_actions[p["action_id"]] == p["action_name"] for p in body["plan"]
        )
        assert (
            json.loads(body["raw_text"])["executable_plan"][0]["action_id"]
            == body["plan"][0]["action_id"]
        )
        by_name = c.post(
            "/act",
            json={
                "env": "EB-Habitat-v0",
                "instruction": INSTR,
                "history": [
                    {
                        "action": "navigate to the sofa",
                        "feedback": "Last action executed successfully.",
                    }
                ],
            },
        )
        assert by_name.json()["diagnostics"]["prompt_sha256"] == sha(expected)


def test_act_with_an_image_uses_the_vision_prompt(habitat_actions):
    policy = Recording()
    with client(policy) as c:
        r = c.post(
            "/act",
            json={
                "env": "habitat",
                "instruction": INSTR,
                "observation": {"image": PNG},
                "options": {"prompt": "infuser", "n_shot": 3, "response_schema": "constrained"},
            },
        )
        assert r.status_code == 200, r.text
        vision = EBPromptBuilder(options=PromptOptions(variant="infuser", n_shot=3)).render_text(
            INSTR, habitat_actions
        )
        assert r.json()["diagnostics"]["prompt_sha256"] == sha(vision)
        assert r.json()["diagnostics"]["constrained"] is True
    content = policy.requests[0].messages[0]["content"]
    assert content[0] == {"type": "image_url", "image_url": {"url": "data:image/png;base64," + PNG}}
    assert "anyOf" in policy.requests[0].response_schema["properties"]["executable_plan"]["items"]


def test_sessions_round_trip(habitat_actions):
    with client() as c:
        created = c.post("/sessions", json={"env": "habitat", "instruction": INSTR})
        assert created.status_code == 201
        sid = created.json()["session_id"]
        assert created.json()["actions"] == list(habitat_actions)
        first = c.post(f"/sessions/{sid}/act", json={})
        assert first.json()["diagnostics"]["prompt_sha256"] == sha(
            EBPromptBuilder(options=PromptOptions(language_only=True)).render_text(
                INSTR, habitat_actions
            )
        )
        executed = [
            {"action_id": 12, "feedback": "Last action executed successfully."},
            {"action_id": 33, "feedback": "Last action is invalid."},
        ]
        second = c.post(f"/sessions/{sid}/act", json={"executed": executed})
        expected = EBPromptBuilder(options=PromptOptions(language_only=True)).render_text(
            INSTR,
            habitat_actions,
            [HistoryEntry(12, executed[0]["feedback"]), HistoryEntry(33, executed[1]["feedback"])],
        )
        assert second.json()["diagnostics"]["prompt_sha256"] == sha(expected)
        view = c.get(f"/sessions/{sid}").json()
        assert [h["action_id"] for h in view["history"]] == [12, 33] and len(view["calls"]) == 2
        assert c.delete(f"/sessions/{sid}").status_code == 204
        assert c.get(f"/sessions/{sid}").status_code == 404
        assert c.post(f"/sessions/{sid}/act", json={}).status_code == 404


def test_chat_history_session_replays_the_conversation():
    policy = Recording()
    with client(policy) as c:
        sid = c.post(
            "/sessions",
            json={"env": "habitat", "instruction": INSTR, "options": {"chat_history": True}},
        ).json()["session_id"]
        c.post(f"/sessions/{sid}/act", json={})
        c.post(f"/sessions/{sid}/act", json={"executed": [{"action_id": 12, "feedback": "ok"}]})
    roles = [m["role"] for m in policy.requests[1].messages]
    assert roles == ["user", "assistant", "user"]
    assert (
        policy.requests[1].messages[2]["content"][0]["text"].startswith("The human instruction is:")
    )
    with client(policy) as c:
        r = c.post(
            "/act", json={"env": "habitat", "instruction": INSTR, "options": {"chat_history": True}}
        )
        assert r.status_code == 422 and "sessions" in r.text


def test_idle_sessions_expire():
    with client(session_ttl_s=0.0) as c:
        sid = c.post("/sessions", json={"env": "habitat", "instruction": INSTR}).json()[
            "session_id"
        ]
        assert c.get(f"/sessions/{sid}").status_code == 404


def test_auth():
    with client(api_key="s3cret") as c:
        body = {"env": "habitat", "instruction": INSTR}
        r = c.post("/act", json=body)
        assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
        assert (
            c.post("/act", json=body, headers={"Authorization": "Bearer nope"}).status_code == 401
        )
        assert (
            c.post("/act", json=body, headers={"Authorization": "Bearer s3cret"}).status_code == 200
        )
        assert c.get("/v1/models").status_code == 401
        assert c.get("/health").status_code == 200


def test_body_and_image_limits():
    with client(max_body_bytes=2000, max_image_bytes=100) as c:
        big = {"env": "habitat", "instruction": "x" * 5000}
        r = c.post("/act", json=big)
        assert r.status_code == 413 and "limit" in r.json()["error"]["message"]

        def chunks():
            yield json.dumps(big).encode()

        assert (
            c.post(
                "/act", content=chunks(), headers={"content-type": "application/json"}
            ).status_code
            == 413
        )
        image = base64.b64encode(b"\x89PNG" + b"\0" * 400).decode()
        r = c.post(
            "/act", json={"env": "habitat", "instruction": INSTR, "observation": {"image": image}}
        )
        assert r.status_code == 413


def test_validation_errors_name_the_field():
    with client() as c:
        r = c.post(
            "/act",
            json={
                "env": "habitat",
                "instruction": INSTR,
                "history": [{"feedback": "x"}],
                "bogus": 1,
            },
        )
        assert r.status_code == 422
        locs = [tuple(d["loc"]) for d in r.json()["detail"]]
        assert ("body", "bogus") in locs and any(loc[:3] == ("body", "history", 0) for loc in locs)
        assert (
            c.post(
                "/act", content=b"{not json", headers={"content-type": "application/json"}
            ).status_code
            == 422
        )
        r = c.post(
            "/act", json={"env": "habitat", "instruction": INSTR, "observation": {"image": "%%%"}}
        )
        assert r.status_code == 422 and "base64" in r.json()["error"]["message"]
        r = c.post("/act", json={"env": "nowhere", "instruction": INSTR})
        assert r.status_code == 422 and "Registered" in r.json()["error"]["message"]


def test_concurrency_limit_answers_429():
    policy = Recording(delay=0.3)
    app = create_app(ServerSettings(access_log=False, max_concurrency=1), policy=policy)

    async def go():
        async with app.router.lifespan_context(app):
            async with httpx.AsyncClient(
                transport=httpx.ASGITransport(app=app), base_url="http://t"
            ) as c:
                body = {"env": "habitat", "instruction": INSTR}
                return await asyncio.gather(c.post("/act", json=body), c.post("/act", json=body))

    statuses = sorted(r.status_code for r in asyncio.run(go()))
    assert statuses == [200, 429]
    limited = next(r for r in asyncio.run(go()) if r.status_code == 429)
    assert limited.headers["retry-after"] == "1"


@pytest.mark.parametrize(
    ("exc", "status"), [(BackendError("upstream 500"), 502), (BackendTimeout("too slow"), 504)]
)
def test_backend_failures_map_to_gateway_errors(exc, status):
    with client(Failing(exc)) as c:
        r = c.post("/act", json={"env": "habitat", "instruction": INSTR})
        assert r.status_code == status and str(exc) in r.json()["error"]["message"]
        assert "Traceback" not in r.text


def test_unexpected_errors_are_500_without_a_trace():
    app = create_app(ServerSettings(access_log=False), policy=Failing(RuntimeError("boom")))
    with TestClient(app, raise_server_exceptions=False) as c:
        r = c.post("/act", json={"env": "habitat", "instruction": INSTR})
        assert r.status_code == 500 and "Traceback" not in r.text and "boom" not in r.text


def test_metrics_are_prometheus_text():
    from prometheus_client.parser import text_string_to_metric_families

    with client() as c:
        c.post("/act", json={"env": "habitat", "instruction": INSTR})
        c.post("/act", json={"env": "habitat"})
        text = c.get("/metrics").text
    families = {f.name: f for f in text_string_to_metric_families(text)}
    requests = families["agent_runtime_http_requests"]
    statuses = {(s.labels["route"], s.labels["status"]) for s in requests.samples}
    assert ("/act", "200") in statuses and ("/act", "422") in statuses
    assert "agent_runtime_http_request_duration_seconds" in families
    assert "agent_runtime_active_sessions" in families and "agent_runtime_decisions" in families


def test_openai_route_models_aliases_and_errors(habitat_actions):
    prompt = EBPromptBuilder().render_text(INSTR, habitat_actions)
    with client(served_model_names=("infuser-7b", "Qwen2-VL-7B-Instruct-infuser")) as c:
        models = [m["id"] for m in c.get("/v1/models").json()["data"]]
        assert models == ["infuser-7b", "Qwen2-VL-7B-Instruct-infuser"]
        msg = [{"role": "user", "content": [{"type": "text", "text": prompt}]}]
        assert (
            c.post("/v1/chat/completions", json={"model": "gpt-4", "messages": msg}).status_code
            == 404
        )
        assert (
            c.post(
                "/v1/chat/completions",
                json={"model": "infuser-7b", "messages": msg, "n": 2},
            ).status_code
            == 422
        )
        nolist = [{"role": "user", "content": "hello"}]
        assert (
            c.post(
                "/v1/chat/completions", json={"model": "infuser-7b", "messages": nolist}
            ).status_code
            == 400
        )


def test_tighten_schema_swaps_in_the_constrained_schema(habitat_actions):
    from agent_runtime.formats.eb.schemas import embodied_planning_schema, response_format

    policy = Recording()
    prompt = EBPromptBuilder().render_text(INSTR, habitat_actions)
    body = {
        "model": "m",
        "messages": [{"role": "user", "content": [{"type": "text", "text": prompt}]}],
        "response_format": response_format(embodied_planning_schema()),
    }
    with client(policy, served_model_names=("m",), tighten_schema=True) as c:
        assert c.post("/v1/chat/completions", json=body).status_code == 200
    with client(policy, served_model_names=("m",)) as c:
        assert c.post("/v1/chat/completions", json=body).status_code == 200
    tight, loose = policy.requests[0].response_schema, policy.requests[1].response_schema
    assert len(tight["properties"]["executable_plan"]["items"]["anyOf"]) == 70
    assert loose == embodied_planning_schema()


def test_openai_client_against_a_real_uvicorn(habitat_actions):
    import openai

    from agent_runtime.formats.eb.parsing import parse_plan
    from agent_runtime.formats.eb.schemas import embodied_planning_schema

    app = create_app(
        ServerSettings(access_log=False, served_model_names=("Qwen2-VL-7B-Instruct",), api_key="k"),
        policy=RandomPolicy(),
    )
    prompt = EBPromptBuilder().render_text(INSTR, habitat_actions)
    with serve(app) as url:
        oai = openai.OpenAI(base_url=url + "/v1", api_key="k", max_retries=0)
        reply = oai.chat.completions.create(
            model="Qwen2-VL-7B-Instruct",
            messages=[
                {
                    "role": "user",
                    "content": [
                        {
                            "type": "image_url",
                            "image_url": {"url": "data:image/jpeg;base64," + PNG},
                        },
                        {"type": "text", "text": prompt},
                    ],
                }
            ],
            response_format={
                "type": "json_schema",
                "json_schema": {"name": "embodied_planning", "schema": embodied_planning_schema()},
            },
            temperature=0,
            max_tokens=2048,
        )
        parsed = parse_plan(reply.choices[0].message.content, habitat_actions)
        assert parsed.ok and reply.model == "Qwen2-VL-7B-Instruct"
        assert [m.id for m in oai.models.list().data] == ["Qwen2-VL-7B-Instruct"]
        with pytest.raises(openai.AuthenticationError):
            openai.OpenAI(base_url=url + "/v1", api_key="wrong", max_retries=0).models.list()


def test_agent_run_through_a_remote_server(tmp_path):
    from agent_runtime.cli import run_main
    from tests.conftest import read_jsonl

    app = create_app(ServerSettings(access_log=False, api_key="k"), policy=RandomPolicy())
    out = tmp_path / "remote"
    with serve(app) as url:
        code = run_main(
            [
                "--episodes",
                "3",
                "--split",
                "base",
                "--policy",
                url,
                "--api-key",
                "k",
                "--out",
                str(out),
                "--no-progress",
                "--no-report",
            ]
        )
        sessions_left = httpx.get(url + "/health").json()["sessions"]
    assert code == 0 and sessions_left == 0
    episodes = read_jsonl(out / "episodes.jsonl")
    assert len(episodes) == 3 and all(e["planner_steps"] >= 1 for e in episodes)
    steps = read_jsonl(out / "steps.jsonl")
    assert any(s["env_step"] is not None for s in steps)


def test_openapi_schema_is_checked_in():
    app = create_app(ServerSettings())
    committed = json.loads((REPO / "docs" / "openapi.json").read_text())
    assert committed == json.loads(json.dumps(app.openapi())), (
        "run: python server.py --openapi > docs/openapi.json"
    )


def test_serve_cli_rejects_the_expert_policy(capsys):
    from server import main

    assert main(["--policy", "expert"]) == 2
    assert "cannot be served" in capsys.readouterr().err


def test_vab_conversations_through_the_openai_route():
    """VAB's own openai-chat agent can point at the server: the system prompt identifies the
    benchmark, scripted policies answer in its format and --tighten-schema adds the reply regex."""
    from agent_runtime.formats.vab.calls import parse_action
    from agent_runtime.formats.vab.prompting import VABPromptBuilder

    first = (
        "Your task goal is: Please put 5.candle into 1.basket.\n"
        "The reachable rooms during the task are: living_room_0, kitchen_0.\n"
        "Action Feedback: None actions before.\nAt Hand Object: None.\n"
        "Current Room: living_room_0.\nVision Input: "
    )
    messages = VABPromptBuilder("omnigibson").messages([], first, image_url="/og_logs/000.png")
    body = {"model": "m", "messages": messages, "temperature": 0, "max_tokens": 512}
    policy = Recording()
    with client(policy, served_model_names=("m",), tighten_schema=True) as c:
        reply = c.post("/v1/chat/completions", json=body).json()
    text = reply["choices"][0]["message"]["content"]
    assert parse_action(text, "omnigibson").error is None
    request = policy.requests[0]
    assert request.context.extra.functions == "omnigibson"
    assert request.context.extra.known == {
        "objects": ["1.basket", "5.candle"],
        "rooms": ["living_room_0", "kitchen_0"],
    }
    assert "5\\.candle" in request.response_regex and request.response_schema is None


def test_vab_fine_tuned_agent_endpoint_round_trips_the_prompt_string():
    """VAB's finetuned_agent.yaml posts a prompt_string prompt and one image as multipart and
    reads {"response": ...}; the server rebuilds the chat, so any backend answers it."""
    from agent_runtime.formats.vab import prompt_string
    from agent_runtime.formats.vab.calls import parse_action
    from agent_runtime.formats.vab.prompting import VABPromptBuilder, VABTurn, system_prompt

    turns = [
        VABTurn(
            "Your task goal is: Put 5.candle into 1.basket.\nVision Input: ",
            "ACTION: move(5.candle)",
        )
    ]
    messages = VABPromptBuilder("omnigibson").messages(
        turns, "Action Feedback: x\nVision Input: ", image_url="file:///og_logs/001.png"
    )
    prompt, image_path = prompt_string.render(messages)
    assert image_path == "/og_logs/001.png" and prompt.endswith("<|assistant|>\n")
    policy = Recording()
    with client(policy, served_model_names=("m",)) as c:
        r = c.post(
            "/vab/generate",
            data={"prompt": prompt},
            files={"image": ("0.png", b"\x89PNG", "image/png")},
        )
        assert r.status_code == 200, r.text
        assert parse_action(r.json()["response"], "omnigibson").error is None
        bad = c.post("/vab/generate", data={"prompt": "no markers"})
        assert bad.status_code == 400
    seen = policy.requests[0].messages
    assert seen[0] == {"role": "system", "content": system_prompt("omnigibson")}
    assert seen[2] == {"role": "assistant", "content": "ACTION: move(5.candle)"}
    assert (
        seen[1]["content"]
        == "Your task goal is: Put 5.candle into 1.basket.\nVision Input: Omitted.\n"
    )
    assert seen[-1]["content"][1]["image_url"]["url"].startswith("data:image/png;base64,")
    assert policy.requests[0].context.extra.functions == "omnigibson"


def test_prompt_string_truncates_like_the_harness():
    from agent_runtime.formats.vab import prompt_string

    msgs = [{"role": "system", "content": "S"}]
    for i in range(40):
        msgs.append(
            {"role": "user", "content": [{"type": "text", "text": f"turn {i} " + "word " * 60}]}
        )
        msgs.append({"role": "assistant", "content": f"ACTION: move({i}.apple)"})
    msgs.append(
        {
            "role": "user",
            "content": [
                {"type": "text", "text": "now"},
                {"type": "image_url", "image_url": {"url": "file:///x.png"}},
            ],
        }
    )
    fmt = prompt_string.PromptStringFormat(text_context_limit=1000)
    prompt, _ = prompt_string.render(msgs, fmt)
    assert prompt_string.TRUNCATED in prompt
    assert (
        "turn 0 " in prompt
        and "turn 1 " in prompt
        and "turn 39 " in prompt
        and "turn 20 " not in prompt
    )
    assert prompt_string.estimate_tokens(prompt) <= 1000 + 200
    parsed = prompt_string.parse(prompt, "data:image/png;base64,AAAA")
    assert parsed[0]["role"] == "system" and parsed[-1]["content"][0]["text"] == "now"
    assert all(prompt_string.TRUNCATED not in str(m["content"]) for m in parsed)


def test_vab_act_returns_a_validated_call():
    """/vab/act: the caller's turns and observation in, the harness's reply and call out."""
    from agent_runtime.policies.base import Generation

    class Fixed:
        name = "fixed"

        def __init__(self, text):
            self.text, self.requests = text, []

        async def generate(self, request):
            self.requests.append(request)
            return Generation(text=self.text)

        async def aclose(self):
            return None

    body = {
        "env": "minecraft",
        "turns": [
            {
                "user_text": "Feedback on the Action: No action before.\nVision Input: ",
                "reply": 'ACTION: look_up("stick")',
            }
        ],
        "observation": {"text": "Feedback on the Action: x\nVision Input: ", "scene": "plains"},
        "options": {"constrained": True, "items": ["stick", "oak_planks"]},
    }
    policy = Fixed(
        'OBSERVATION: a\nTHOUGHT: 1. planks\n\n2. sticks\n3. x\nACTION: craft("Stick", 4)'
    )
    with client(policy) as c:
        r = c.post("/vab/act", json=body)
        assert r.status_code == 200, r.text
        out = r.json()
        assert out["call"] == {"name": "craft", "args": ["stick", 4], "action": 'craft("Stick", 4)'}
        assert out["reply"].count("\n") == 3  # the THOUGHT truncation kept two plan lines
        req = policy.requests[0]
        assert req.response_regex is not None and "oak_planks" in req.response_regex
        assert req.messages[1]["content"][0]["text"].endswith("Vision Input: Omitted.\n")
        assert req.messages[-1]["content"][0]["text"].endswith("Vision Input: plains\n")
        policy.text = "I would craft a stick"
        bad = c.post("/vab/act", json=body).json()
        assert bad["call"] is None and bad["error_kind"] == "missing_action"
        wrong = c.post("/vab/act", json={**body, "env": "habitat"})
        assert wrong.status_code == 422 and "POST /act" in wrong.json()["error"]["message"]
        assert c.post("/vab/act", json={**body, "extra": 1}).status_code == 422


class Replying:
    """Answers every request with the queued texts, in order (the last one repeats)."""

    name = "replying"

    def __init__(self, *texts: str) -> None:
        self.texts = list(texts)
        self.requests: list[GenerationRequest] = []

    async def generate(self, request):
        from agent_runtime.policies.base import Generation

        self.requests.append(request)
        return Generation(self.texts[min(len(self.requests), len(self.texts)) - 1])

    async def aclose(self):
        return None


FENCED = (
    '```json\n{"executable_plan": [{"action_id": 12, "action_name": "navigate to the sofa"}]}\n```'
)


def test_act_parses_as_the_harness_unless_repair_is_asked():
    with client(Replying(FENCED)) as c:
        body = {"env": "habitat", "instruction": INSTR}
        strict = c.post("/act", json=body).json()
        assert strict["diagnostics"]["status"] == "invalid_output" and strict["plan"] == []
        opts = {**body, "options": {"repair": True}}
        repaired = c.post("/act", json=opts).json()
        assert repaired["diagnostics"]["repairs"] == ["code_fence"]
        assert [p["action_id"] for p in repaired["plan"]] == [12]


def test_act_renders_for_the_harness_model(habitat_actions):
    # --harness-model (or options.harness_model) selects EmbodiedBench's template for the name.
    from agent_runtime.formats.eb.harness_models import format_template

    policy = Replying(FENCED)
    with client(policy, harness_model="claude-3-5-sonnet") as c:
        c.post("/act", json={"env": "habitat", "instruction": INSTR})
        c.post(
            "/act", json={"env": "habitat", "instruction": INSTR, "options": {"harness_model": "x"}}
        )
    texts = [r.messages[-1]["content"][-1]["text"] for r in policy.requests]
    assert texts[0].endswith(format_template(True)) and not texts[1].endswith(format_template(True))


def test_chat_session_keeps_unusable_replies_in_the_conversation():
    policy = Replying("not json", FENCED)
    with client(policy) as c:
        sid = c.post(
            "/sessions",
            json={"env": "habitat", "instruction": INSTR, "options": {"chat_history": True}},
        ).json()["session_id"]
        c.post(f"/sessions/{sid}/act", json={})
        c.post(f"/sessions/{sid}/act", json={})
    second = policy.requests[1].messages
    assert [m["role"] for m in second] == ["user", "assistant", "user"]
    assert second[1]["content"][0]["text"] == "not json"


@pytest.mark.parametrize(
    "argv",
    [
        ["--policy", "vllm", "--model", "smollm2", "--max-model-len", "2048"],
        ["--policy", "vllm", "--vllm-mode", "server", "--model", "smollm2"],
        ["--policy", "llamacpp", "--model", "smollm2"],
        ["--policy", "openai", "--model", "m", "--base-url", "http://127.0.0.1:9/v1"],
        ["--policy", "http://127.0.0.1:9"],
        ["--policy", "random", "--inject-failures", "0.3"],
    ],
    ids=lambda a: a[1],
)
def test_every_policy_agent_run_accepts_is_built_from_the_serve_flags(argv):
    """`agent-serve --policy vllm --model smollm2` used to fail with TypeError: only the
    openai policy's options were forwarded."""
    from agent_runtime.policies import make_policy
    from server import parse_serve_options, settings_from_options

    settings = settings_from_options(parse_serve_options(argv))
    policy = make_policy(
        settings.policy, inject_failures=settings.inject_failures, **settings.policy_options
    )
    assert policy.name
    if settings.policy == "vllm":
        assert settings.policy_options["model"] == "smollm2"
        inner = policy
        assert inner.max_model_len in (2048, 8192) and inner.mode in ("inproc", "server")


def test_serve_options_from_a_config_file(tmp_path):
    from server import parse_serve_options

    cfg = tmp_path / "serve.yaml"
    cfg.write_text("policy: random\nmax_concurrency: 3\nserved_model_name: [a, b]\n")
    o = parse_serve_options(["--config", str(cfg), "--max-concurrency", "5"])
    assert o.max_concurrency == 5 and o.served_model_name == ["a", "b"]
