"""Bad command-line input: one line, exit 2, before any work."""

from __future__ import annotations

import json
import time

import pytest

from agent_runtime.cli import prompt_main, run_main
from tests.conftest import read_jsonl


def _one_line_error(capsys, prog: str = "agent-run") -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"{prog}: error: "), err
    return err[0]


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["--env", "alfred", "--episodes", "301"], "has 300 episodes in all splits"),
        (["--env", "alfred", "--split", "base", "--episodes", "51"], "has 50 episodes"),
        (["--episodes", "99999999999999999999"], "--episodes"),
        (["--episodes", "0"], "--episodes"),
        (["--concurrency", "0"], "--concurrency"),
        (["--inject-failures", "nan"], "--inject-failures"),
        (["--inject-failures", "1.5"], "--inject-failures"),
        (["--timeout", "-1"], "--timeout"),
        (["--max-retries", "-2"], "--max-retries"),
        (["--env", "nowhere"], "unknown environment 'nowhere'"),
        (["--split", "nope"], "unknown split 'nope'"),
        (["--max-rounds", "5"], "--max-rounds applies to VisualAgentBench"),
        (["--resume"], "--resume needs --out"),
        (["--policy", "vllm"], "needs --model"),
        (["--policy", "nosuch"], "unknown policy"),
        (["--env-option", "launch"], "--env-option"),
    ],
)
def test_bad_values_are_one_line_and_exit_2(args, says, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    start = time.monotonic()
    assert run_main([*args, "--no-progress"]) == 2
    assert says in _one_line_error(capsys)
    assert time.monotonic() - start < 5
    assert not (tmp_path / "runs").exists()  # no work started


def test_out_naming_a_file(tmp_path, capsys):
    target = tmp_path / "file.txt"
    target.write_text("x")
    assert run_main(["--out", str(target), "--no-progress"]) == 2
    assert "is not a directory" in _one_line_error(capsys)


def _finished_run(tmp_path):
    out = tmp_path / "run"
    assert run_main(["--episodes", "6", "--out", str(out), "--no-progress", "--no-report"]) == 0
    return out


def test_resume_refuses_a_corrupt_config(tmp_path, capsys):
    out = _finished_run(tmp_path)
    capsys.readouterr()
    (out / "config.json").write_text("{not json")
    assert run_main(["--out", str(out), "--resume", "--no-progress"]) == 2
    assert "config.json is unreadable" in _one_line_error(capsys)


@pytest.mark.parametrize(
    "line",
    [b"\x00\x01\xff\xfe binary\n", b'{"some": "other tool"}\n'],
    ids=["binary", "foreign"],
)
def test_resume_refuses_a_line_it_did_not_write(tmp_path, capsys, line):
    out = _finished_run(tmp_path)
    capsys.readouterr()
    before = (out / "episodes.jsonl").read_bytes()
    lines = before.split(b"\n")
    (out / "episodes.jsonl").write_bytes(b"\n".join([lines[0], line.rstrip(b"\n"), *lines[1:]]))
    assert run_main(["--out", str(out), "--resume", "--no-progress"]) == 2
    message = _one_line_error(capsys)
    assert "episodes.jsonl" in message


def test_resume_refuses_another_split_and_keeps_the_config(tmp_path, capsys):
    out = _finished_run(tmp_path)
    capsys.readouterr()
    config = (out / "config.json").read_text()
    assert run_main(["--out", str(out), "--resume", "--split", "base", "--no-progress"]) == 2
    assert "split was 'all', now 'base'" in _one_line_error(capsys)
    assert (out / "config.json").read_text() == config


def test_resume_takes_the_options_from_the_run_and_says_what_it_repaired(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["--episodes", "8", "--inject-failures", "0.5", "--seed", "3"]
    assert run_main([*args, "--out", str(out), "--no-progress", "--no-report"]) == 0
    data = (out / "episodes.jsonl").read_bytes()
    (out / "episodes.jsonl").write_bytes(data[: data.rfind(b"\n", 0, len(data) - 1) + 10])
    capsys.readouterr()
    # no options repeated: --resume reads them from config.json
    assert run_main(["--out", str(out), "--resume", "--no-progress", "--no-report"]) == 0
    err = capsys.readouterr().err
    assert "a partial last line (a crash mid-write) was cut off" in err
    episodes = read_jsonl(out / "episodes.jsonl")
    assert len(episodes) == 8 and len({e["episode_id"] for e in episodes}) == 8
    recorded = json.loads((out / "config.json").read_text())
    assert recorded["options"]["inject_failures"] == 0.5 and len(recorded["resumes"]) == 1


def test_config_file_round_trips_a_run(tmp_path):
    first = tmp_path / "a"
    args = ["--episodes", "6", "--inject-failures", "0.4", "--seed", "7", "--n-shot", "3"]
    assert run_main([*args, "--out", str(first), "--no-progress", "--no-report"]) == 0
    second = tmp_path / "b"
    assert (
        run_main(
            [
                "--config",
                str(first / "config.json"),
                "--out",
                str(second),
                "--no-progress",
                "--no-report",
            ]
        )
        == 0
    )

    def content(path):
        rows = read_jsonl(path / "episodes.jsonl")
        return sorted(
            ({k: v for k, v in r.items() if k != "episode_elapsed_seconds"} for r in rows),
            key=lambda r: r["episode_id"],
        )

    assert content(first) == content(second)
    a = json.loads((first / "config.json").read_text())["options"]
    b = json.loads((second / "config.json").read_text())["options"]
    assert a == b and a["n_shot"] == 3 and a["seed"] == 7


def test_config_file_in_yaml_with_flags_overriding_it(tmp_path):
    cfg = tmp_path / "run.yaml"
    cfg.write_text("episodes: 4\nseed: 5\ninject_failures: 0.2\n")
    out = tmp_path / "r"
    assert (
        run_main(
            [
                "--config",
                str(cfg),
                "--episodes",
                "3",
                "--out",
                str(out),
                "--no-progress",
                "--no-report",
            ]
        )
        == 0
    )
    options = json.loads((out / "config.json").read_text())["options"]
    assert options["episodes"] == 3 and options["seed"] == 5 and options["inject_failures"] == 0.2


def test_config_file_with_an_unknown_option(tmp_path, capsys):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("episodez: 4\n")
    assert run_main(["--config", str(cfg), "--no-progress"]) == 2
    assert "unknown option(s) in the config: episodez" in _one_line_error(capsys)


def test_help_shows_every_default(capsys):
    from agent_runtime.cli import run_parser
    from agent_runtime.options import RunOptions

    text = run_parser().format_help()
    for name in RunOptions.model_fields:
        assert f"--{name.rstrip('_').replace('_', '-')}" in text or name == "schema_", name
    assert text.count("(default") >= len(RunOptions.model_fields)
    assert "(default: 50)" in text and "(default: habitat)" in text


def test_prompt_history_nested_deeply(tmp_path, capsys):
    history = tmp_path / "h.json"
    history.write_text("[" * 10_000 + "]" * 10_000)
    rc = prompt_main(["--env", "habitat", "--instruction", "x", "--history", str(history)])
    assert rc == 2 and "nested too deeply" in _one_line_error(capsys, "agent-prompt")


@pytest.mark.parametrize("episode", ["base/999", "nope/1", "base/x"])
def test_prompt_unknown_episode_id(episode, capsys):
    rc = prompt_main(["--env", "habitat", "--instruction", "x", "--episode-id", episode])
    assert rc == 2 and episode in _one_line_error(capsys, "agent-prompt")


def test_serve_port_out_of_range(capsys):
    from server import main

    assert main(["--port", "99999"]) == 2
    assert "--port" in _one_line_error(capsys, "agent-serve")


def test_serve_port_in_use(capsys):
    import socket

    from server import main

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["--port", str(port)]) == 2
    assert f"cannot listen on 127.0.0.1:{port}" in _one_line_error(capsys, "agent-serve")
