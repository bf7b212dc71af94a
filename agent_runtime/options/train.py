"""`agent-train`'s options: the one source of its flags, of `--config FILE` and of the options
recorded in the output folder's `train_config.json`.

Defaults are the paper's training configuration (INFUSER appendix B.1, Table 7: AdamW, learning
rate 1e-5, cosine schedule, warmup ratio 0.1, weight decay 0.01, effective batch 64, 5 epochs on
EmbodiedBench, seed 42, BF16, 8,192 tokens), full fine-tuning of the language model.
Fields marked `resume="free"` may change when the output folder is resumed; any other change
is refused (the checkpoint would no longer be what its recorded config says).
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, JsonValue, model_validator

from agent_runtime.errors import ConfigError
from agent_runtime.options.fields import LogFields

Precision = Literal["auto", "fp32", "bf16", "fp16"]
SaveDtype = Literal["auto", "float32", "bfloat16", "float16"]

_FREE: dict[str, JsonValue] = {"resume": "free"}
_NOT_SAVED: dict[str, JsonValue] = {"saved": False, "resume": "free"}


class DataFields(LogFields):
    """Data."""

    data: Path = Field(
        Path("synth"),
        description="agent-synth's output folder, its llamafactory/ folder or a LLaMA-Factory "
        "dataset_info.json (sharegpt, text-only); a resumed run checks its files' hashes",
        json_schema_extra={"metavar": "DIR", "resume": "free"},
    )
    dataset: list[str] = Field(
        default_factory=list,
        description="datasets of dataset_info.json to train on (repeatable; default: all)",
        json_schema_extra={"metavar": "NAME"},
    )
    max_examples: int | None = Field(
        None,
        ge=1,
        le=10_000_000,
        description="train on this many examples, drawn without replacement with --seed "
        "(default: all), e.g. to give two datasets the same size",
        json_schema_extra={"metavar": "N"},
    )
    max_length: int = Field(
        8192,
        ge=16,
        le=1_000_000,
        description="tokens per example (prompt and reply under the chat template); longer "
        "examples are left out and counted, never truncated",
    )
    target_json: Literal["compact", "as-is"] = Field(
        "compact",
        description="replies that are JSON objects are trained without the spaces json.dumps puts "
        "after ':' and ',' (compact), which is what constrained decoding in the vllm policy "
        "emits (disable_any_whitespace), or exactly as the dataset has them",
    )


class TrainOptions(DataFields):
    """`agent-train`: supervised fine-tuning on agent-synth's LLaMA-Factory dataset."""

    model: str = Field(
        "smollm2",
        description="base model: an embedded name (smollm2), a local checkpoint folder or a "
        "Hugging Face id",
    )
    out: Path = Field(
        Path("trained"),
        description="output folder: the checkpoint that `agent-run --policy vllm --model OUT` "
        "loads, with train_config.json (options, data hashes) beside it; run again to resume",
        json_schema_extra={"saved": False, "resume": "free"},
    )
    method: Literal["full", "lora"] = Field(
        "full", description="full fine-tuning, or LoRA (merged into the saved checkpoint)"
    )
    lora_rank: int = Field(16, ge=1, le=4096, description="LoRA rank")
    lora_alpha: float = Field(32.0, gt=0, le=1e6, description="LoRA alpha")
    lora_dropout: float = Field(0.05, ge=0.0, lt=1.0, description="LoRA dropout")
    lora_target: str = Field(
        "all-linear",
        description="LoRA target modules: all-linear or comma-separated module names",
    )
    epochs: float = Field(5.0, gt=0, le=10_000, description="passes over the data")
    max_steps: int | None = Field(
        None, ge=1, le=100_000_000, description="optimizer steps (instead of --epochs)"
    )
    learning_rate: float = Field(1e-5, gt=0, le=1.0, description="peak learning rate")
    lr_scheduler: Literal["cosine", "linear", "constant", "constant_with_warmup"] = Field(
        "cosine", description="learning-rate schedule"
    )
    warmup_ratio: float = Field(0.1, ge=0.0, lt=1.0, description="share of steps warming up")
    weight_decay: float = Field(0.01, ge=0.0, le=10.0, description="AdamW weight decay")
    batch_size: int = Field(
        64, ge=1, le=1_000_000, description="effective batch (examples per optimizer step)"
    )
    micro_batch_size: int = Field(
        1,
        ge=1,
        le=4096,
        description="examples per forward pass; the rest of --batch-size is gradient accumulation",
    )
    precision: Precision = Field(
        "auto",
        description="mixed precision: auto is bf16 on a GPU that has it, else fp32 (bf16 on a "
        "CPU with AMX is about twice as fast as fp32)",
    )
    save_dtype: SaveDtype = Field(
        "auto", description="dtype of the saved checkpoint (auto: the base model's)"
    )
    gradient_checkpointing: bool = Field(
        False, description="recompute activations in the backward pass (less memory, slower)"
    )
    freeze_vision: bool = Field(
        True,
        description="freeze a vision tower and multi-modal projector if the model has them "
        "(Table 7)",
    )
    seed: int = Field(42, ge=0, le=2**32 - 1, description="seed of initialisation and data order")
    save_steps: int = Field(
        50,
        ge=1,
        le=100_000_000,
        description="write a resumable trainer checkpoint every N optimizer steps",
        json_schema_extra=_FREE,
    )
    logging_steps: int = Field(
        1,
        ge=1,
        le=100_000_000,
        description="log the loss every N optimizer steps",
        json_schema_extra=_FREE,
    )
    keep_checkpoints: bool = Field(
        False,
        description="keep the trainer checkpoints (optimizer state) after training finishes",
        json_schema_extra=_FREE,
    )
    progress: bool = Field(
        True,
        description="progress bar on a terminal, else one line per logged step",
        json_schema_extra=_FREE,
    )
    dry_run: bool = Field(
        False,
        description="check the data and the output folder, print what would be trained, exit",
        json_schema_extra=_NOT_SAVED,
    )

    @model_validator(mode="after")
    def _consistent(self) -> TrainOptions:
        if self.batch_size % self.micro_batch_size:
            raise ConfigError(
                f"--batch-size {self.batch_size} is not a multiple of --micro-batch-size "
                f"{self.micro_batch_size}"
            )
        if self.out.exists() and not self.out.is_dir():
            raise ConfigError(f"--out {self.out} exists and is not a directory")
        if not self.lora_target.strip():
            raise ConfigError("--lora-target is empty")
        return self

    @property
    def accumulation(self) -> int:
        return self.batch_size // self.micro_batch_size
