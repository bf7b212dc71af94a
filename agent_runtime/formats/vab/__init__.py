"""VisualAgentBench (VAB-OmniGibson, VAB-Minecraft): the one-call-per-turn chat format. Each
round the model answers `OBSERVATION/THOUGHT/ACTION` with one python-style call, and the env
answers with the harness's feedback (ENV_REFERENCE §4-§6)."""

from __future__ import annotations

import random
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agent_runtime.envs import EnvInfo
from agent_runtime.errors import ConfigError
from agent_runtime.formats import VAB_CALL
from agent_runtime.formats.base import ChatPlan, LoopConfig
from agent_runtime.formats.loop import LoopFormat
from agent_runtime.formats.vab import replies
from agent_runtime.formats.vab.episode import VABConfig, VABEpisodeRunner
from agent_runtime.options import PromptCommandOptions, RunOptions, SynthOptions
from agent_runtime.policies.base import Generation, Policy, PolicyContext
from agent_runtime.records import EpisodeRecord


class VABFormat(LoopFormat):
    name = VAB_CALL
    layout = "vab"
    default_max_tokens = 512  # configs/agents/openai-chat.yaml: max_tokens 512
    config_type = VABConfig
    runner = VABEpisodeRunner

    def loop_config(self, o: RunOptions) -> LoopConfig:
        return VABConfig(
            temperature=o.temperature,
            max_tokens=o.resolved_max_tokens(),
            top_p=o.top_p,
            max_text_length=o.resolved_max_text_length(o.policy),
            repair=o.repair,
            constrained=o.resolved_schema(o.policy) == "constrained",
        )

    def check_run_options(self, o: RunOptions) -> None:
        if o.policy.startswith(("http://", "https://")):
            raise ConfigError(
                "remote /act sessions speak EmbodiedBench plans; for a VisualAgentBench env point "
                "--policy openai --base-url http://HOST:PORT/v1 at the server's OpenAI endpoint"
            )

    async def limit_warning(
        self, info: EnvInfo, episode_id: str, loop: LoopConfig, env_kwargs: dict[str, Any]
    ) -> str | None:
        return None  # the reply regex bounds each line; 512 tokens fit its longest reply

    def expert_reply(self, ctx: PolicyContext) -> str:
        return replies.expert_reply(ctx)

    def random_reply(self, ctx: PolicyContext, rng: random.Random, max_items: int = 1) -> str:
        return replies.random_reply(ctx, rng)

    def replay_reply(self, ctx: PolicyContext, recorded: Sequence[str]) -> str:
        return replies.replay_reply(ctx, recorded)

    def inject(self, generation: Generation, ctx: PolicyContext, rng: random.Random) -> Generation:
        return replies.inject(generation, ctx, rng)

    def check_synth_options(self, o: SynthOptions) -> None:
        if (
            o.source != "expert"
            or o.layout != "serving"
            or o.guidance != "expert"
            or o.n_shot != 10
        ):
            raise ConfigError(
                "--source, --layout, --guidance and --n-shot apply to EmbodiedBench envs; VAB "
                "examples are the harness's conversations"
            )

    def synth_roles(self, options: SynthOptions, llm: Policy | None) -> tuple[Any, Any]:
        from agent_runtime.formats.vab import synth as vs

        annotator = vs.LLMVABAnnotator(llm) if options.annotator == "llm" and llm else None
        injector = vs.LLMVABInjector(llm) if options.injector == "llm" and llm else None
        return annotator or vs.TemplateVABAnnotator(), injector or vs.TaxonomyVABInjector()

    async def synthesize_episode(
        self, config: Any, episode_id: str, annotator: Any, injector: Any, rng: random.Random
    ) -> tuple[dict[str, Any], list[Any], Any]:
        from agent_runtime.formats.vab.synth import synthesize_vab_episode

        return await synthesize_vab_episode(config, episode_id, annotator, injector, rng)

    def print_prompt(self, options: PromptCommandOptions, env_id: str) -> str:
        from agent_runtime.formats.vab.prompt_cli import print_prompt

        return print_prompt(options, env_id)

    def summary_extras(self, records: Sequence[EpisodeRecord]) -> dict[str, Any]:
        """VAB's `average_reward` (OG/task.py, MC/task.py::calculate_overall) and statuses."""
        rewards = [r.vab_reward for r in records if r.vab_reward is not None]
        if not rewards:
            return {}
        statuses: dict[str, int] = {}
        for r in records:
            if r.sample_status:
                statuses[r.sample_status] = statuses.get(r.sample_status, 0) + 1
        return {
            "average_reward": sum(rewards) / len(rewards),
            "sample_status": dict(sorted(statuses.items())),
        }

    def decoding_text(self, summary: dict[str, Any]) -> str:
        d = summary.get("decoding", {})
        if d.get("constrained"):
            return "constrained by the VAB reply regex"
        return f"{d.get('schema', '?')} schema"

    def summary_lines(self, summary: dict[str, Any]) -> list[str]:
        return []

    def export(
        self, run_dir: Path, into: Path | None, model: str | None, exp: str | None, **kw: Any
    ) -> Path:
        from agent_runtime.formats.vab.layout import export_vab

        if "vab_analysis_keys" in kw:
            kw["analysis_keys"] = kw.pop("vab_analysis_keys")
        return export_vab(run_dir, into, model, **kw)

    def recognise_chat(
        self,
        messages: list[dict[str, Any]],
        schema: dict[str, Any] | None,
        schema_name: str | None,
        tighten: bool,
    ) -> ChatPlan | None:
        from agent_runtime.formats.vab.chat import recognise

        return recognise(messages, schema, tighten)

    def is_layout(self, path: Path) -> bool:
        from agent_runtime.formats.vab.layout_read import is_vab

        return is_vab(path)

    def read_layout(self, path: Path) -> list[Any]:
        from agent_runtime.formats.vab.layout_read import read_vab

        return read_vab(path)


FORMAT = VABFormat()
