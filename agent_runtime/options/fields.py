"""The option groups the commands share (prompt, decoding, policy and backend, logging), the
base model with its field metadata, and the helpers that parse option values."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, JsonValue, field_validator

from agent_runtime.errors import ConfigError

SchemaMode = Literal["generic", "constrained", "none"]
NamePolicyName = Literal["trust-id", "trust-name", "reject"]
LOCAL_ENGINES = ("vllm", "llamacpp")
MAX_EPISODES = 100_000

_SECRET: dict[str, JsonValue] = {"saved": False, "resume": "free"}
_FREE: dict[str, JsonValue] = {"resume": "free"}


class _Options(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True)

    @field_validator("*", mode="after")
    @classmethod
    def _no_nan(cls, value: Any) -> Any:
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError("must be a finite number")
        return value

    @classmethod
    def saved_fields(cls) -> list[str]:
        return [n for n, f in cls.model_fields.items() if _extra(f).get("saved", True)]

    @classmethod
    def resume_fields(cls) -> list[str]:
        """Fields that change what an episode means: a resumed run must keep them."""
        return [
            n
            for n, f in cls.model_fields.items()
            if _extra(f).get("saved", True) and _extra(f).get("resume") != "free"
        ]

    def saved(self) -> dict[str, Any]:
        """What `config.json` records (and `--config` reads back)."""
        return self.model_dump(mode="json", include=set(self.saved_fields()), by_alias=True)


def _extra(field: Any) -> dict[str, Any]:
    extra = field.json_schema_extra
    return extra if isinstance(extra, dict) else {}


# -- groups ------------------------------------------------------------------------------------
class PromptFields(_Options):
    """Prompt (EmbodiedBench)."""

    prompt: Literal["eb", "infuser"] = Field(
        "eb", description="prompt variant: EmbodiedBench's or the INFUSER SFT prompt"
    )
    n_shot: int = Field(10, ge=0, le=100, description="in-context examples")
    language_only: bool = Field(False, description="text-only prompt, no image")
    chat_history: bool = Field(False, description="EmbodiedBench chat_history mode")
    env_feedback: bool = Field(True, description="show env feedback in the history")
    image_position: Literal["before", "after"] = Field(
        "before", description="image part before or after the text"
    )
    harness_model: str | None = Field(
        None,
        description="the model name EmbodiedBench should believe it talks to: its output-format "
        "template, image labels and reply rewrite for the names it special-cases "
        "(default: --model)",
        json_schema_extra={"metavar": "NAME"},
    )


class DecodingFields(_Options):
    """Decoding and parsing."""

    schema_: SchemaMode | None = Field(
        None,
        alias="schema",
        description="response schema: EmbodiedBench's generic one, the per-episode constrained "
        "one, or none (default: constrained for vllm/llamacpp, else generic)",
        json_schema_extra={"flag": "--schema"},
    )
    max_text_length: int | None = Field(
        None,
        ge=1,
        le=100_000,
        description="maxLength of the constrained schema's text fields "
        "(default: 200 for vllm/llamacpp; small models loop inside unbounded strings)",
    )
    max_plan_items: int = Field(
        20, ge=1, le=100, description="maxItems of the constrained schema (the harness's limit)"
    )
    name_policy: NamePolicyName = Field(
        "trust-id", description="when action_id and action_name disagree"
    )
    repair: bool = Field(
        False,
        description="repair model outputs the harness rejects (code fences, prose around the "
        "JSON, trailing commas, python dicts, string ids); off: parse exactly as the harness",
    )
    temperature: float = Field(0.0, ge=0.0, le=2.0, description="sampling temperature")
    top_p: float = Field(1.0, gt=0.0, le=1.0, description="nucleus sampling")
    max_tokens: int | None = Field(
        None,
        ge=1,
        le=1_000_000,
        description="completion limit (default 2048; 512 for VisualAgentBench, as its "
        "openai-chat agent)",
    )

    model_config = ConfigDict(populate_by_name=True)

    def resolved_schema(self, policy: str) -> SchemaMode:
        if self.schema_ is not None:
            return self.schema_
        return "constrained" if policy in LOCAL_ENGINES else "generic"

    def resolved_max_text_length(self, policy: str) -> int | None:
        if self.max_text_length is None and policy in LOCAL_ENGINES:
            return 200
        return self.max_text_length


class PolicyFields(_Options):
    """Policy and backend."""

    policy: str = Field(
        "expert",
        description="expert, random, replay:FILE, openai, vllm, llamacpp or http://HOST:PORT",
    )
    inject_failures: float = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description="replace one action per plan with a plausible wrong one, with probability RHO",
        json_schema_extra={"metavar": "RHO"},
    )
    model: str | None = Field(
        None, description="model name or path (openai, vllm, llamacpp; 'smollm2' is embedded)"
    )
    base_url: list[str] = Field(
        default_factory=list,
        description="OpenAI-compatible base URL, e.g. http://127.0.0.1:8000/v1; repeat it (or "
        "give a file of URLs, one a line) for several engine replicas: calls are balanced by "
        "outstanding requests, every call of an episode on one replica",
        json_schema_extra=_FREE,
    )
    api_key: str | None = Field(
        None,
        description="backend API key (default: $OPENAI_API_KEY; $AGENT_API_KEY for http://)",
        json_schema_extra=_SECRET,
    )
    timeout: float = Field(
        120.0, gt=0, le=86_400, description="per-attempt timeout, seconds", json_schema_extra=_FREE
    )
    max_retries: int = Field(
        3,
        ge=0,
        le=100,
        description="retries of a failed backend call (transport errors, 429, 5xx, bad bodies)",
        json_schema_extra=_FREE,
    )
    call_deadline: float = Field(
        600.0,
        gt=0,
        le=86_400,
        description="overall seconds per backend call, retries and waits included",
        json_schema_extra=_FREE,
    )
    vllm_mode: Literal["inproc", "server"] = Field(
        "inproc", description="vllm: in-process engine or a managed OpenAI-compatible server"
    )
    dtype: str | None = Field(None, description="vllm: dtype (default auto; float32 embedded)")
    max_model_len: int = Field(8192, ge=16, le=10_000_000, description="vllm: context length")
    tensor_parallel_size: int = Field(1, ge=1, le=1024, description="vllm: GPUs per engine")
    gpu_memory_utilization: float | None = Field(
        None, gt=0.0, le=1.0, description="vllm: share of GPU memory the engine may take"
    )
    prefix_caching: bool = Field(True, description="vllm: automatic prefix caching")

    @field_validator("base_url", mode="before")
    @classmethod
    def _url_list(cls, value: Any) -> Any:
        if value is None:
            return []
        return [value] if isinstance(value, str) else value

    @field_validator("base_url", mode="after")
    @classmethod
    def _urls(cls, value: list[str]) -> list[str]:
        return expand_base_urls(value)

    def policy_kwargs(
        self,
        env_id: str | None = None,
        out: Path | None = None,
        extra: dict[str, Any] | None = None,
    ) -> dict[str, Any]:
        """Keyword options for `make_policy(self.policy, ...)`, whatever the policy."""
        name = self.policy
        if name in LOCAL_ENGINES and not self.model:
            raise ConfigError(f"--policy {name} needs --model PATH_OR_NAME (e.g. smollm2)")
        if name == "llamacpp":
            return {"model": self.model, "n_ctx": self.max_model_len}
        if name == "vllm":
            return {
                "model": self.model,
                "mode": self.vllm_mode,
                "dtype": self.dtype,
                "max_model_len": self.max_model_len,
                "tensor_parallel_size": self.tensor_parallel_size,
                "gpu_memory_utilization": self.gpu_memory_utilization,
                "enable_prefix_caching": self.prefix_caching,
                "log_dir": out,
            }
        retry = {
            "timeout": self.timeout,
            "max_retries": self.max_retries,
            "deadline": self.call_deadline,
        }
        if name.startswith(("http://", "https://")):
            return {
                "env": env_id,
                "options": dict(extra or {}),
                "api_key": self.api_key or os.environ.get("AGENT_API_KEY"),
                **retry,
            }
        shared = {
            "model": self.model,
            "base_url": self.base_url[0] if len(self.base_url) == 1 else list(self.base_url),
            "api_key": self.api_key or os.environ.get("OPENAI_API_KEY"),
            **retry,
        }
        if name == "openai":
            return shared
        # Any other policy takes what its factory names of these (make_policy filters them), so
        # a new backend needs no option of its own to get a model, a server and the retry policy;
        # the scripted policies name none.
        return {**shared, "max_model_len": self.max_model_len, "log_dir": out}


class LogFields(_Options):
    """Logging."""

    log_level: Literal["debug", "info", "warning", "error"] = Field(
        "warning",
        description="the least severe log lines shown (stderr)",
        json_schema_extra=_FREE,
    )
    log_json: bool = Field(
        False, description="log as one JSON object per line", json_schema_extra=_FREE
    )


def expand_base_urls(values: list[str]) -> list[str]:
    """`--base-url` values as URLs: a value that is not an http(s) URL names a file of URLs
    (one a line; blank lines and `#` comments skipped). Duplicates are refused."""
    urls: list[str] = []
    for value in values:
        value = value.strip()
        if value.startswith(("http://", "https://")):
            urls.append(value)
            continue
        try:
            lines = Path(value).read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(
                f"--base-url {value!r} is neither an http(s):// URL nor a readable file of URLs "
                f"({type(exc).__name__})"
            ) from None
        found = [ln.split("#", 1)[0].strip() for ln in lines]
        found = [u for u in found if u]
        bad = [u for u in found if not u.startswith(("http://", "https://"))]
        if bad or not found:
            why = f"holds {bad[0]!r}, not an http(s):// URL" if bad else "holds no URL"
            raise ConfigError(f"--base-url file {value} {why}")
        urls += found
    seen = [u.rstrip("/") for u in urls]
    twice = sorted({u for u in seen if seen.count(u) > 1})
    if twice:
        raise ConfigError(f"--base-url lists {twice[0]} more than once")
    return urls


_EXAMPLE = """'{"GPU": 0.25}'"""


def _worker_resources(value: Any) -> Any:
    """`--worker-resources '{"GPU": 0.25}'`: a JSON object of Ray resource amounts."""
    if isinstance(value, str):
        try:
            value = json.loads(value)
        except ValueError as exc:
            raise ConfigError(f"must be a JSON object such as {_EXAMPLE} ({exc})") from None
    if not isinstance(value, dict):
        raise ConfigError(f"must be a JSON object such as {_EXAMPLE}")
    for name, amount in value.items():
        if not name or not isinstance(amount, int | float) or isinstance(amount, bool):
            raise ConfigError(f"resource {name!r} needs a number, got {amount!r}")
        if not math.isfinite(amount) or amount < 0:
            raise ConfigError(f"resource {name!r} must be a finite amount >= 0, got {amount!r}")
    return value


# -- commands ----------------------------------------------------------------------------------
