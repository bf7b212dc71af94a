"""`agent-synth`'s options."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator

from agent_runtime.errors import ConfigError
from agent_runtime.options.fields import (
    _SECRET,
    MAX_EPISODES,
    LogFields,
)


class SynthOptions(LogFields):
    """`agent-synth`: INFUSER failure-recovery training data from expert trajectories."""

    env: str = Field("habitat", description="environment name or registry id")
    split: str = Field("all", description="one split, or 'all'")
    episodes: int = Field(50, ge=1, le=MAX_EPISODES, description="number of episodes")
    rho: float = Field(
        0.5, ge=0.0, le=1.0, description="probability of injecting at each eligible step"
    )
    annotator: Literal["template", "llm"] = Field("template", description="who writes reasoning")
    injector: Literal["taxonomy", "llm"] = Field("taxonomy", description="who proposes failures")
    guidance: Literal["expert", "none"] = Field(
        "expert",
        description="show the expert recovery actions in the failure input (none = Table 5 "
        "ablation)",
    )
    layout: Literal["serving", "paper"] = Field(
        "serving",
        description="failure inputs in the runtime's replanning prompt, or the paper's recovery "
        "SFT prompt",
    )
    source: Literal["expert", "record"] = Field(
        "expert",
        description="trajectories from the simulator's expert, or (EB-ALFRED) the record's plan",
    )
    n_shot: int = Field(
        10,
        ge=0,
        le=100,
        description="in-context examples in the inputs' serving prompt (evaluate with the same "
        "agent-run --n-shot)",
    )
    model: str | None = Field(
        None, description="LLM for --annotator/--injector llm (OpenAI-compatible)"
    )
    base_url: str | None = Field(None, description="the LLM's OpenAI-compatible base URL")
    api_key: str | None = Field(
        None, description="the LLM's key (default: $OPENAI_API_KEY)", json_schema_extra=_SECRET
    )
    cache: Path | None = Field(
        None,
        description="LLM response cache (default: $XDG_CACHE_HOME/infuser-runtime/llm-cache)",
    )
    repair: bool = Field(
        False,
        description="accept LLM answers the harness's parser rejects (code fences, prose, python "
        "dicts); off: they are rejected and retried",
    )
    concurrency: int = Field(4, ge=1, le=4096, description="episodes in flight")
    seed: int = Field(0, ge=0, le=2**63 - 1, description="seed of the injection draws")
    out: Path = Field(Path("synth"), description="output directory")
    resume: bool = Field(False, description="continue --out", json_schema_extra={"saved": False})
    progress: bool = Field(True, description="progress bar (on a terminal only)")

    @model_validator(mode="after")
    def _fits_env(self) -> SynthOptions:
        from agent_runtime.envs import available_episodes, resolve_env

        info = resolve_env(self.env)
        available = available_episodes(info, self.split)
        if self.episodes > available:
            raise ConfigError(
                f"{info.env_id} has {available} episodes; got --episodes {self.episodes}"
            )
        from agent_runtime.formats import get_format

        get_format(info.format).check_synth_options(self)
        if "llm" in (self.annotator, self.injector) and not (self.model and self.base_url):
            raise ConfigError("--annotator/--injector llm need --model NAME and --base-url URL")
        return self
