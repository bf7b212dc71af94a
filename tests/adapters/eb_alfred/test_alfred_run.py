"""EB-ALFRED end to end through agent-run and the server."""

from __future__ import annotations

import json

import pytest

from agent_runtime.cli import run_main
from tests.conftest import read_jsonl


def _summary(out):
    return json.loads((out / "summary.json").read_text())


@pytest.mark.slow
def test_expert_random_and_injected_runs_on_all_300(tmp_path):
    out = tmp_path / "expert"
    assert (
        run_main(
            [
                "--env",
                "alfred",
                "--split",
                "all",
                "--episodes",
                "300",
                "--out",
                str(out),
                "--no-progress",
                "--no-report",
            ]
        )
        == 0
    )
    s = _summary(out)
    assert s["episodes"] == 300 and len(s["splits"]) == 6
    assert all(v["success_rate"] >= 0.95 for v in s["splits"].values())
    rnd = tmp_path / "random"
    assert (
        run_main(
            [
                "--env",
                "alfred",
                "--episodes",
                "300",
                "--policy",
                "random",
                "--out",
                str(rnd),
                "--no-progress",
                "--no-report",
            ]
        )
        == 0
    )
    assert _summary(rnd)["success_rate"] < 0.05
    inj = tmp_path / "inject"
    assert (
        run_main(
            [
                "--env",
                "alfred",
                "--episodes",
                "300",
                "--inject-failures",
                "0.3",
                "--out",
                str(inj),
                "--no-progress",
                "--no-report",
            ]
        )
        == 0
    )
    si = _summary(inj)
    assert (
        si["success_rate"] >= 0.90
        and si["injected_failures"] > 50
        and si["failure_taxonomy"]["subtypes"]["unclassified"] < si["failed_actions"] * 0.1
    )


def test_alfred_prompts_use_the_episode_action_list(tmp_path):
    out = tmp_path / "one"
    assert (
        run_main(
            [
                "--env",
                "alfred",
                "--split",
                "long_horizon",
                "--episodes",
                "1",
                "--out",
                str(out),
                "--no-progress",
                "--no-report",
            ]
        )
        == 0
    )
    step = read_jsonl(out / "steps.jsonl")[0]
    assert step["action_name"] and step["success"] is True


def test_server_act_for_alfred():
    from fastapi.testclient import TestClient

    from agent_runtime.policies.random_policy import RandomPolicy
    from server import ServerSettings, create_app

    with TestClient(create_app(ServerSettings(access_log=False), policy=RandomPolicy())) as c:
        r = c.post(
            "/act",
            json={"env": "alfred", "instruction": "Rinse off a ladle and move it to the table."},
        )
        assert r.status_code == 200 and r.json()["plan"]
        assert all(
            p["action_id"] < 162 for p in r.json()["plan"]
        )  # the default list is the global one
