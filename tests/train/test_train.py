"""agent-train: reading agent-synth's LLaMA-Factory dataset, the resumable output folder, its
options and errors (no training library needed), and the end-to-end smoke test in the CI's
vllm-cpu stage (`pytest -m vllm tests/train/test_train.py`): train a few steps (the loss goes down),
save, resume, load the checkpoint into vLLM and run one episode through it."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import sys
from pathlib import Path

import pytest

from agent_runtime.cli.synth import main as synth_main
from agent_runtime.cli.train import main as train_main
from agent_runtime.cli.train import parse_options
from agent_runtime.errors import ConfigError, MissingDependency, ResultsError
from agent_runtime.formats.eb.prompting import EBPromptBuilder, PromptOptions
from agent_runtime.options.train import TrainOptions
from agent_runtime.synth.examples import read_examples
from agent_runtime.train import data, outdir

HAS_TRAIN = all(importlib.util.find_spec(m) is not None for m in ("trl", "datasets", "torch"))
needs_train = pytest.mark.skipif(not HAS_TRAIN, reason="the train extra is not installed")
# torch, transformers, trl and vllm raise deprecation and resource warnings of their own.
library_warnings = pytest.mark.filterwarnings(
    "ignore::DeprecationWarning",
    "ignore::FutureWarning",
    "ignore::UserWarning",
    "ignore::ResourceWarning",
    "ignore::pytest.PytestUnraisableExceptionWarning",
)


@pytest.fixture(scope="module")
def synth_out(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth") / "s"
    args = ["--env", "habitat", "--episodes", "3", "--rho", "1.0", "--n-shot", "0"]
    assert synth_main([*args, "--out", str(out), "--no-progress"]) == 0
    return out


# -- the dataset ------------------------------------------------------------------------------
def test_the_dataset_is_agent_synths_examples_as_prompt_and_reply(synth_out):
    examples = read_examples(synth_out / "examples.jsonl")
    for where in (
        synth_out,
        synth_out / "llamafactory",
        synth_out / "llamafactory" / data.INFO_FILE,
    ):
        ds = data.load(where)
        assert ds.folder == synth_out / "llamafactory" and ds.names == ["infuser_eb_habitat"]
        assert [c.completion for c in ds.chats] == [e.output for e in examples]
        assert [c.prompt for c in ds.chats] == [
            [{"role": "user", "content": e.input}] for e in examples
        ]
    assert {e.kind for e in examples} == {"success", "failure"}
    hashes = data.file_hashes(ds)
    assert set(hashes) == {"dataset_info.json", "infuser_eb_habitat.json"}
    raw = (synth_out / "llamafactory" / "infuser_eb_habitat.json").read_bytes()
    assert hashes["infuser_eb_habitat.json"] == hashlib.sha256(raw).hexdigest()
    with pytest.raises(ConfigError, match="not in"):
        data.load(synth_out, ["other"])
    with pytest.raises(ConfigError, match="no dataset_info.json"):
        data.load(synth_out / "nothing-here")


def test_n_shot_zero_inputs_are_the_serving_prompt_without_examples(synth_out):
    """agent-synth --n-shot 0 writes the prompt `agent-run --prompt infuser --n-shot 0
    --language-only` sends (the train/serve match the benchmark relies on)."""
    from agent_runtime.formats.eb.prompting import HistoryEntry
    from agent_runtime.formats.eb.synth.trajectory import collect

    examples = [e for e in read_examples(synth_out / "examples.jsonl") if e.kind == "success"]
    e = next(x for x in examples if x.step > 0)
    traj = collect("EB-Habitat-v0", e.episode_id)
    history = [HistoryEntry(s.action_id, s.feedback) for s in traj.steps[: e.step]]
    served = EBPromptBuilder(
        "eb_habitat", PromptOptions(variant="infuser", n_shot=0, language_only=True), traj.split
    ).render_text(traj.instruction, traj.actions, history)
    ten = EBPromptBuilder(
        "eb_habitat", PromptOptions(variant="infuser", n_shot=10, language_only=True), traj.split
    ).render_text(traj.instruction, traj.actions, history)
    assert e.input == served and len(ten) > len(served) + 1000


def _write(folder: Path, info: dict, rows: list) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "dataset_info.json").write_text(json.dumps(info))
    (folder / "d.json").write_text(json.dumps(rows))
    return folder


def test_llama_factory_sharegpt_defaults_and_bad_rows(tmp_path):
    # LLaMA-Factory's sharegpt defaults: conversations / from / value / human / gpt
    info = {"d": {"file_name": "d.json", "formatting": "sharegpt", "columns": {"system": "system"}}}
    rows = [
        {
            "system": "be brief",
            "conversations": [
                {"from": "human", "value": "hi"},
                {"from": "gpt", "value": "hello"},
                {"from": "human", "value": "plan?"},
                {"from": "gpt", "value": '{"a": 1}'},
            ],
        }
    ]
    chat = data.load(_write(tmp_path / "ok", info, rows)).chats[0]
    assert chat.prompt == [
        {"role": "system", "content": "be brief"},
        {"role": "user", "content": "hi"},
        {"role": "assistant", "content": "hello"},
        {"role": "user", "content": "plan?"},
    ]
    assert chat.completion == '{"a": 1}'
    bad = [
        ({"d": {"file_name": "d.json"}}, rows, "formatting 'alpaca'"),
        (info, [{"conversations": [{"from": "human", "value": "x"}]}], "last turn must be"),
        (info, [{"conversations": [{"from": "robot", "value": "x"}]}], "expected 'from' one of"),
        (
            {"d": {**info["d"], "columns": {"images": "images"}}},
            [{**rows[0], "images": ["a.png"]}],
            "has images",
        ),
        (info, {"not": "a list"}, "JSON list"),
    ]
    for k, (i, r, says) in enumerate(bad):
        with pytest.raises(ConfigError, match=says):
            data.load(_write(tmp_path / f"bad{k}", i, r))


def test_compact_json_targets_and_seeded_selection():
    text = '{"reasoning_and_reflection": "a, b: c", "executable_plan": [{"action_id": 3, "action_name": "x"}]}'
    compact = data.compact_json(text)
    assert json.loads(compact) == json.loads(text)
    assert (
        compact
        == '{"reasoning_and_reflection":"a, b: c","executable_plan":[{"action_id":3,"action_name":"x"}]}'
    )
    assert data.compact_json("not json") == "not json" and data.compact_json("[1, 2]") == "[1, 2]"
    chats = [data.Chat("d", i, [], str(i)) for i in range(50)]
    picked = data.select(chats, 10, seed=7)
    assert picked == data.select(chats, 10, seed=7) != data.select(chats, 10, seed=8)
    assert len(picked) == 10 and [c.index for c in picked] == sorted(c.index for c in picked)
    assert data.select(chats, None, 0) == chats == data.select(chats, 500, 0)


# -- the output folder ------------------------------------------------------------------------
def _record(tmp_path: Path, **options) -> tuple[TrainOptions, dict]:
    opts = TrainOptions(out=tmp_path / "out", **options)
    return opts, outdir.record(opts, {"d.json": "aa"}, {"config_sha256": "bb"})


def test_the_output_folder_resumes_finishes_or_refuses(tmp_path):
    opts, rec = _record(tmp_path)
    assert outdir.plan(opts.out, rec).state == "new"
    opts.out.mkdir()
    assert outdir.plan(opts.out, rec).state == "new"  # empty
    (opts.out / "stray.txt").write_text("x")
    with pytest.raises(ResultsError, match="not empty"):
        outdir.plan(opts.out, rec)
    (opts.out / "stray.txt").unlink()
    outdir.start(opts.out, rec, "new")
    plan = outdir.plan(opts.out, rec)
    assert plan.state == "resume" and plan.checkpoint is None
    for step in (2, 10, 4):
        ck = opts.out / "checkpoints" / f"checkpoint-{step}"
        ck.mkdir(parents=True)
        (ck / "trainer_state.json").write_text("{}")
    (opts.out / "checkpoints" / "checkpoint-12").mkdir()  # cut off while saving
    assert outdir.plan(opts.out, rec).checkpoint == opts.out / "checkpoints" / "checkpoint-10"
    # options that do not change the checkpoint may differ on resume
    _, free = _record(tmp_path, save_steps=7, progress=False, logging_steps=3)
    assert outdir.plan(opts.out, free).state == "resume"
    outdir.start(opts.out, free, "resume")
    assert len(json.loads((opts.out / outdir.CONFIG_FILE).read_text())["resumes"]) == 1
    # anything else is refused, naming what differs
    _, other = _record(tmp_path, learning_rate=2e-5)
    with pytest.raises(ConfigError, match=r"--learning-rate 1e-05 -> 2e-05"):
        outdir.plan(opts.out, other)
    other_data = outdir.record(opts, {"d.json": "cc"}, {"config_sha256": "bb"})
    with pytest.raises(ConfigError, match=r"data files differ \(d.json\)"):
        outdir.plan(opts.out, other_data)
    outdir.write_json(opts.out / outdir.DONE_FILE, {"steps": 3})
    assert outdir.plan(opts.out, rec) == outdir.Plan("done", done={"steps": 3})


def test_cli_refuses_another_config_in_one_line_and_reports_a_finished_run(
    synth_out, tmp_path, capsys
):
    """Neither needs the training library: both are decided before any model is loaded."""
    from agent_runtime.cli.train import base_model

    base = tmp_path / "base"  # a stand-in base model: what the record identifies it by
    base.mkdir()
    (base / "config.json").write_text('{"model_type": "llama"}')
    (base / "model.safetensors").write_bytes(b"\0" * 8)
    out = tmp_path / "t"
    args = ["--data", str(synth_out), "--out", str(out), "--model", str(base)]
    _, identity = base_model(str(base))
    assert identity["weights"] == {"model.safetensors": 8}
    rec = outdir.record(parse_options(args), data.file_hashes(data.load(synth_out)), identity)
    out.mkdir()
    outdir.start(out, rec, "new")
    outdir.write_json(out / outdir.DONE_FILE, {"steps": 5})
    assert train_main(args) == 0
    assert "already trained" in capsys.readouterr().out
    assert train_main([*args, "--epochs", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--epochs 5.0 -> 2.0" in err[0] and "choose another --out" in err[0]
    (synth_out / "llamafactory" / "extra.json").write_text("[]")  # not a dataset: no change
    try:
        assert train_main(args) == 0
    finally:
        (synth_out / "llamafactory" / "extra.json").unlink()
    (base / "config.json").write_text('{"model_type": "llama", "x": 1}')
    assert train_main(args) == 2
    assert "the base model differs" in capsys.readouterr().err


def test_options_errors_are_one_line_exit_2(tmp_path, capsys):
    for bad, says in (
        (["--batch-size", "6", "--micro-batch-size", "4"], "not a multiple"),
        (["--learning-rate", "0"], "--learning-rate"),
        (["--method", "qlora"], None),
        (["--data", str(tmp_path / "missing")], "no dataset_info.json"),
    ):
        if says is None:
            with pytest.raises(SystemExit):
                train_main(bad)
            capsys.readouterr()
            continue
        assert train_main([*bad, "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and says in err[0], err
    cfg = tmp_path / "train.yaml"
    cfg.write_text("method: lora\nlora_rank: 8\nepochs: 1\n")
    opts = parse_options(["--config", str(cfg), "--epochs", "2"])
    assert (opts.method, opts.lora_rank, opts.epochs, opts.batch_size) == ("lora", 8, 2.0, 64)
    assert opts.accumulation == 64 and "out" not in opts.saved() and "dry_run" not in opts.saved()


def test_missing_training_library_names_the_extra(monkeypatch):
    from agent_runtime.train import trainer

    monkeypatch.setitem(sys.modules, "trl", None)
    with pytest.raises(MissingDependency, match=r"infuser-runtime\[train\]"):
        trainer.check_dependencies()


def test_the_core_does_not_import_the_training_library():
    from tests.test_import_graph import import_graph

    graph = import_graph()
    users = sorted(m for m, deps in graph.items() if "agent_runtime.train.trainer" in deps)
    assert users == ["agent_runtime.cli.train"]
    src = (Path(__file__).parents[2] / "agent_runtime" / "train" / "trainer.py").read_text()
    top = [line for line in src.splitlines() if line.startswith(("import ", "from "))]
    assert not any(m in line for line in top for m in ("trl", "torch", "transformers", "peft"))


# -- end to end (the CI's vllm-cpu stage) -------------------------------------------------------
@pytest.mark.vllm  # the CI stage that installs the train extra
@needs_train
@library_warnings
def test_dry_run_counts_tokens_and_changes_nothing(synth_out, tmp_path, capsys):
    out = tmp_path / "t"
    assert (
        train_main(
            ["--data", str(synth_out), "--out", str(out), "--dry-run", "--max-length", "2000"]
        )
        == 0
    )
    err = capsys.readouterr().err
    assert "longer than 2000 tokens left out" in err and not out.exists()


@pytest.mark.vllm
@needs_train
@library_warnings
def test_train_resume_and_serve_the_checkpoint_in_vllm(synth_out, tmp_path, monkeypatch, capsys):
    from agent_runtime.cli import run_main
    from agent_runtime.train import trainer

    out = tmp_path / "trained"
    args = [
        "--data", str(synth_out), "--out", str(out), "--max-examples", "3", "--batch-size", "1",
        "--max-steps", "6", "--learning-rate", "1e-4", "--lr-scheduler", "constant",
        "--warmup-ratio", "0", "--save-steps", "2", "--precision", "bf16", "--no-progress",
    ]  # fmt: skip

    # The first run dies right after its checkpoint at step 2 ...
    class Killed(Exception):
        pass

    build = trainer._Recorder.build

    def interrupting(transformers, path, notify):
        recorder = build(transformers, path, notify)

        def on_save(args, state, control, **kw):
            if state.global_step == 2:
                raise Killed

        recorder.on_save = on_save
        return recorder

    monkeypatch.setattr(trainer._Recorder, "build", staticmethod(interrupting))
    with pytest.raises(Killed):
        train_main(args)
    monkeypatch.setattr(trainer._Recorder, "build", staticmethod(build))
    assert (out / "checkpoints" / "checkpoint-2").is_dir() and not (out / outdir.DONE_FILE).exists()
    # ... and the same command resumes it.
    assert train_main(args) == 0
    done = json.loads((out / outdir.DONE_FILE).read_text())
    assert done["resumed_from"] == "checkpoint-2" and done["steps"] == 6
    steps = [json.loads(line) for line in (out / outdir.LOG_FILE).read_text().splitlines()]
    assert [s["step"] for s in steps] == [1, 2, 3, 4, 5, 6]  # none lost, none twice
    losses = [s["loss"] for s in steps]
    assert max(losses[-2:]) < losses[0], losses  # three examples, seen twice each
    record = json.loads((out / outdir.CONFIG_FILE).read_text())
    raw = (synth_out / "llamafactory" / "infuser_eb_habitat.json").read_bytes()
    assert (
        record["fingerprint"]["data"]["infuser_eb_habitat.json"] == hashlib.sha256(raw).hexdigest()
    )
    assert len(record["resumes"]) == 1 and not (out / "checkpoints").exists()
    assert {"config.json", "model.safetensors", "tokenizer.json", "chat_template.jinja"} <= {
        p.name for p in out.iterdir()
    }
    capsys.readouterr()
    assert train_main(args) == 0 and "already trained" in capsys.readouterr().out
    assert train_main([*args, "--learning-rate", "2e-4"]) == 2

    # The checkpoint serves: one held-out episode through vLLM with the training prompt.
    run_out = tmp_path / "run"
    assert run_main([
        "--env", "habitat", "--episode-id", "base/10", "--policy", "vllm", "--model", str(out),
        "--prompt", "infuser", "--n-shot", "0", "--language-only", "--out", str(run_out),
        "--no-progress", "--no-report",
    ]) == 0  # fmt: skip
    summary = json.loads((run_out / "summary.json").read_text())
    assert summary["episodes"] == 1 and summary["parse_errors"] == 0
    assert summary["backend"]["model"] == str(out) and summary["decoding"]["constrained"] is True


@pytest.mark.vllm
@needs_train
@library_warnings
def test_lora_is_merged_into_a_plain_checkpoint(synth_out, tmp_path):
    """--method lora: adapters trained and merged, so the folder is the base architecture with
    changed weights and no adapter files (what vLLM loads as any model folder)."""
    import torch
    import transformers

    from agent_runtime.models import resolve_model

    out = tmp_path / "lora"
    args = [
        "--data", str(synth_out), "--out", str(out), "--method", "lora", "--lora-rank", "4",
        "--max-examples", "2", "--batch-size", "1", "--max-steps", "2", "--learning-rate", "1e-2",
        "--warmup-ratio", "0", "--precision", "bf16", "--no-progress",
    ]  # fmt: skip
    assert train_main(args) == 0
    names = {p.name for p in out.iterdir()}
    assert {"config.json", "model.safetensors", "tokenizer.json"} <= names
    assert not {n for n in names if n.startswith("adapter_")}, names
    base_path = resolve_model("smollm2")
    base = transformers.AutoModelForCausalLM.from_pretrained(base_path, dtype=torch.float32)
    merged = transformers.AutoModelForCausalLM.from_pretrained(str(out), dtype=torch.float32)
    assert type(merged) is type(base)
    b, m = base.state_dict(), merged.state_dict()
    assert set(m) == set(b)  # no lora_A / lora_B left
    changed = [k for k in b if not torch.equal(b[k], m[k])]
    assert changed and all("proj" in k for k in changed), changed[:5]
    done = json.loads((out / outdir.DONE_FILE).read_text())
    assert done["steps"] == 2


# -- the benchmark's figures --------------------------------------------------------------------
def test_the_benchmarks_figures_match_the_runs_own_summary(tmp_path):
    """bench_infuser_effect.py's headline table, on a real (expert policy) run: the success
    interval is the summary's, and the episode-level figures recompute from the records."""
    import importlib.util as iu

    from agent_runtime.cli import run_main
    from agent_runtime.report import load_run

    spec = iu.spec_from_file_location(
        "bench_infuser_effect", Path(__file__).parents[2] / "benchmarks" / "bench_infuser_effect.py"
    )
    bench = iu.module_from_spec(spec)
    spec.loader.exec_module(bench)
    out = tmp_path / "run"
    args = ["--env", "habitat", "--limit", "0-11", "--inject-failures", "0.5", "--out", str(out)]
    assert run_main([*args, "--no-progress", "--no-report"]) == 0
    run = load_run(out, "expert+inj")
    summary = json.loads((out / "summary.json").read_text())
    figs = bench.figures(run)
    si = summary["success_interval"]
    assert figs["Success (%)"] == (100 * si["mean"], 100 * si["low"], 100 * si["high"])
    failed = [e for e in run.episodes if e.failed_actions]
    assert failed and figs["... of which succeeded (%)"][0] == 100.0 * sum(
        e.success for e in failed
    ) / len(failed)
    assert figs["Recovery rate, Table 6 (%)"][0] == summary["error_persistence"]["recovery_rate"]
    for v, lo, hi in figs.values():
        assert lo <= v <= hi
    assert bench.boot([1.0, 0.0] * 5, lambda xs: sum(xs) / len(xs)) == bench.boot(
        [1.0, 0.0] * 5, lambda xs: sum(xs) / len(xs)
    )
    table = bench.headline(["expert+inj"], [run])
    assert "Success (%)" in table and "Episodes" in table.splitlines()[-1]
