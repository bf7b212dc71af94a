"""Supervised fine-tuning with TRL's SFTTrainer (the extra `train`; imported only here, only
when training starts).

Each example is a conversational prompt/completion pair: TRL renders the prompt with the
model's chat template and `add_generation_prompt=True` (what the vllm policy sends,
`policies/vllm_backend.py`) and takes the loss on the reply tokens only. LoRA adapters are merged
before saving, so the folder is a plain checkpoint for vLLM.
"""

from __future__ import annotations

import json
import logging
import math
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from agent_runtime.errors import ConfigError, MissingDependency
from agent_runtime.options.train import TrainOptions
from agent_runtime.train import outdir
from agent_runtime.train.data import Chat, compact_json

log = logging.getLogger(__name__)
Notify = Callable[[str], None]
# Module names of the parts Table 7 freezes in a VLM (Qwen2.5-VL's `visual`, LLaVA-style
# `vision_tower` / `multi_modal_projector`, Idefics3's `vision_model` / `connector`).
VISION_PARTS = ("visual", "vision_tower", "vision_model", "multi_modal_projector", "connector")


def _libraries() -> tuple[Any, Any, Any, Any]:
    try:
        import datasets
        import torch
        import transformers
        import trl
    except ImportError as exc:
        raise MissingDependency(exc.name or "trl", "train") from exc
    return torch, transformers, trl, datasets


def check_dependencies() -> None:
    _libraries()


def tokenizer_of(path: str) -> Any:
    _, transformers, _, _ = _libraries()
    tokenizer = transformers.AutoTokenizer.from_pretrained(path)
    if not getattr(tokenizer, "chat_template", None):
        raise ConfigError(
            f"the base model {path} has no chat template; agent-train trains chat models "
            "(the served prompt is rendered with it)"
        )
    if tokenizer.pad_token is None:
        tokenizer.pad_token = tokenizer.eos_token
    return tokenizer


def completion_of(chat: Chat, opts: TrainOptions) -> str:
    return compact_json(chat.completion) if opts.target_json == "compact" else chat.completion


def token_lengths(chats: list[Chat], tokenizer: Any, opts: TrainOptions) -> list[int]:
    """Tokens of each example as trained (prompt and reply under the chat template)."""
    lengths = []
    for chat in chats:
        messages = [*chat.prompt, {"role": "assistant", "content": completion_of(chat, opts)}]
        ids = tokenizer.apply_chat_template(messages, tokenize=True, return_dict=True)
        lengths.append(len(ids["input_ids"]))
    return lengths


def resolve_precision(opts: TrainOptions, torch: Any) -> str:
    cuda = bool(torch.cuda.is_available())
    if opts.precision == "auto":
        return "bf16" if cuda and torch.cuda.is_bf16_supported() else "fp32"
    if opts.precision == "fp16" and not cuda:
        raise ConfigError("--precision fp16 needs a GPU (use bf16 or fp32 on a CPU)")
    return opts.precision


def _dtype(name: str, torch: Any) -> Any:
    return {"float32": torch.float32, "bfloat16": torch.bfloat16, "float16": torch.float16}[name]


def _base_dtype(path: str) -> str:
    try:
        config = json.loads((Path(path) / "config.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return "float32"
    value = config.get("torch_dtype") or config.get("dtype") or "float32"
    return value if value in ("float32", "bfloat16", "float16") else "float32"


class _Recorder:
    """A TrainerCallback (built lazily: transformers is optional) that appends each logged
    step to train_log.jsonl and, without a progress bar, prints it as one line."""

    @staticmethod
    def build(transformers: Any, path: Path, notify: Notify | None) -> Any:
        class Recorder(transformers.TrainerCallback):  # type: ignore[misc]
            def __init__(self) -> None:
                self.started = time.monotonic()
                self.losses: list[tuple[int, float]] = []

            def on_log(
                self, args: Any, state: Any, control: Any, logs: Any = None, **kw: Any
            ) -> None:
                logs = dict(logs or {})
                if "loss" not in logs:
                    return
                line = {
                    "step": int(state.global_step),
                    "max_steps": int(state.max_steps),
                    "epoch": logs.get("epoch"),
                    "loss": float(logs["loss"]),
                    "learning_rate": logs.get("learning_rate"),
                    "grad_norm": logs.get("grad_norm"),
                    "elapsed_s": round(time.monotonic() - self.started, 2),
                }
                self.losses.append((line["step"], line["loss"]))
                with path.open("a", encoding="utf-8") as fh:
                    fh.write(json.dumps(line) + "\n")
                if notify is not None:
                    notify(
                        f"step {line['step']}/{line['max_steps']}  loss {line['loss']:.4f}  "
                        f"lr {float(line['learning_rate'] or 0):.2e}  "
                        f"epoch {float(line['epoch'] or 0):.2f}"
                    )

        return Recorder()


def _trim_log(path: Path, up_to: int) -> None:
    """A resumed run restarts after its checkpoint: drop the lines logged past it."""
    if not path.exists():
        return
    kept = [
        line
        for line in path.read_text(encoding="utf-8").splitlines()
        if line.strip() and json.loads(line)["step"] <= up_to
    ]
    path.write_text("".join(k + "\n" for k in kept), encoding="utf-8")


def _freeze_vision(model: Any) -> int:
    frozen = 0
    for name, param in model.named_parameters():
        if any(part in name.split(".") for part in VISION_PARTS):
            param.requires_grad_(False)
            frozen += param.numel()
    return frozen


def train(
    opts: TrainOptions,
    chats: list[Chat],
    model_path: str,
    tokenizer: Any,
    checkpoint: Path | None,
    notify: Notify | None = None,
) -> dict[str, Any]:
    """Train on `chats` into `opts.out` (resuming from `checkpoint`); returns what
    training.json records."""
    torch, transformers, trl, datasets = _libraries()
    out = opts.out
    precision = resolve_precision(opts, torch)
    cuda = bool(torch.cuda.is_available())
    log_path = out / outdir.LOG_FILE
    if checkpoint is None:
        log_path.unlink(missing_ok=True)
    else:
        state = json.loads((checkpoint / "trainer_state.json").read_text(encoding="utf-8"))
        _trim_log(log_path, int(state.get("global_step", 0)))

    rows = [
        {
            "prompt": chat.prompt,
            "completion": [{"role": "assistant", "content": completion_of(chat, opts)}],
        }
        for chat in chats
    ]
    dataset = datasets.Dataset.from_list(rows)
    # Full fine-tuning keeps float32 master weights under mixed precision. LoRA's frozen base
    # sits in the compute dtype only when that is the dtype it is stored in: loading a float32
    # base in bf16 would round every frozen weight, and the merged checkpoint would carry the
    # rounding into weights training never touched.
    half = {"bf16": "bfloat16", "fp16": "float16"}.get(precision)
    lora_in_half = opts.method == "lora" and half is not None and _base_dtype(model_path) == half
    load_dtype = half if lora_in_half and half else "float32"
    model = transformers.AutoModelForCausalLM.from_pretrained(
        model_path, dtype=_dtype(load_dtype, torch)
    )
    frozen = _freeze_vision(model) if opts.freeze_vision else 0
    peft_config = None
    if opts.method == "lora":
        try:
            import peft
        except ImportError as exc:
            raise MissingDependency("peft", "train") from exc
        targets: Any = (
            "all-linear"
            if opts.lora_target.strip() == "all-linear"
            else [t.strip() for t in opts.lora_target.split(",") if t.strip()]
        )
        peft_config = peft.LoraConfig(
            r=opts.lora_rank,
            lora_alpha=opts.lora_alpha,
            lora_dropout=opts.lora_dropout,
            target_modules=targets,
            task_type="CAUSAL_LM",
        )
    bar = bool(opts.progress and sys.stderr.isatty())
    if not bar:  # a log file gets no progress bars (recorder lines instead)
        datasets.disable_progress_bars()
        transformers.utils.logging.disable_progress_bar()
    args = trl.SFTConfig(
        output_dir=str(out / outdir.CHECKPOINTS),
        per_device_train_batch_size=opts.micro_batch_size,
        gradient_accumulation_steps=opts.accumulation,
        num_train_epochs=opts.epochs,
        max_steps=opts.max_steps if opts.max_steps is not None else -1,
        learning_rate=opts.learning_rate,
        lr_scheduler_type=opts.lr_scheduler,
        warmup_steps=opts.warmup_ratio,  # a float in [0, 1) is a ratio of the steps
        weight_decay=opts.weight_decay,
        adam_beta1=0.9,
        adam_beta2=0.999,
        adam_epsilon=1e-8,
        seed=opts.seed,
        data_seed=opts.seed,
        bf16=precision == "bf16",
        fp16=precision == "fp16",
        use_cpu=not cuda,
        gradient_checkpointing=opts.gradient_checkpointing,
        logging_steps=opts.logging_steps,
        save_strategy="steps",
        save_steps=opts.save_steps,
        save_total_limit=1,
        report_to="none",
        disable_tqdm=not bar,
        max_length=None,  # examples over --max-length were left out, never truncated
        completion_only_loss=True,
        packing=False,
        dataloader_num_workers=0,
    )
    recorder = _Recorder.build(transformers, log_path, None if bar or not opts.progress else notify)
    trainer = trl.SFTTrainer(
        model=model,
        args=args,
        train_dataset=dataset,
        processing_class=tokenizer,
        peft_config=peft_config,
        callbacks=[recorder],
    )
    if not bar:  # our recorder prints the logged steps; the trainer would print them again
        trainer.remove_callback(transformers.PrinterCallback)
    started = time.monotonic()
    result = trainer.train(resume_from_checkpoint=str(checkpoint) if checkpoint else None)
    seconds = time.monotonic() - started
    trained = trainer.model
    if opts.method == "lora":
        trained = trained.merge_and_unload()
    save_dtype = _base_dtype(model_path) if opts.save_dtype == "auto" else opts.save_dtype
    trained = trained.to(_dtype(save_dtype, torch))
    trained.config.use_cache = True
    trained.save_pretrained(str(out), safe_serialization=True)
    tokenizer.save_pretrained(str(out))
    if not opts.keep_checkpoints:
        shutil.rmtree(out / outdir.CHECKPOINTS, ignore_errors=True)
    history = (
        [
            json.loads(line)
            for line in log_path.read_text(encoding="utf-8").splitlines()
            if line.strip()
        ]
        if log_path.exists()
        else []
    )
    losses = [h["loss"] for h in history if math.isfinite(h["loss"])]
    steps = int(trainer.state.global_step)
    return {
        "finished_at": _now(),
        "steps": steps,
        "examples": len(chats),
        "epochs": float(trainer.state.epoch or 0.0),
        "first_loss": losses[0] if losses else None,
        "last_loss": losses[-1] if losses else None,
        "train_loss": float(getattr(result, "training_loss", float("nan"))),
        "seconds": round(seconds, 1),
        "seconds_per_step": round(seconds / max(1, steps - _start_step(checkpoint)), 2),
        "resumed_from": checkpoint.name if checkpoint else None,
        "device": "cuda" if cuda else "cpu",
        "precision": precision,
        "saved_dtype": save_dtype,
        "frozen_vision_parameters": frozen,
        "libraries": {
            "trl": trl.__version__,
            "transformers": transformers.__version__,
            "torch": torch.__version__,
        },
    }


def _start_step(checkpoint: Path | None) -> int:
    return int(checkpoint.name.removeprefix("checkpoint-")) if checkpoint else 0


def _now() -> str:
    from agent_runtime import provenance

    return provenance.now()
