"""The VisualAgentBench service behind its routes: `/vab/act` (the finished turns and the new
observation in, the reply post-processed as the harness would, and the validated call or the
harness's message out) and `/vab/generate` (the harness's fine-tuned-agent protocol: a
prompt_string and an image)."""

from __future__ import annotations

import base64
import time

from agent_runtime.actions import ActionSpace
from agent_runtime.envs import resolve_env
from agent_runtime.errors import ConfigError, ReplyTaskError
from agent_runtime.formats import VAB_CALL
from agent_runtime.formats.vab.calls import parse_action, postprocess_reply
from agent_runtime.formats.vab.episode import VABContext
from agent_runtime.formats.vab.grammar import reply_regex
from agent_runtime.formats.vab.prompting import VABPromptBuilder, VABTurn
from agent_runtime.policies.base import GenerationRequest, PolicyContext
from agent_runtime.records import UsageRecord
from agent_runtime.serving.chat import ChatService
from agent_runtime.serving.core import ServiceCore
from agent_runtime.serving.errors import BadRequest, PayloadTooLarge, WrongRoute
from agent_runtime.serving.images import image_data_url
from agent_runtime.wire import (
    ChatCompletionBody,
    TimingsOut,
    VABActRequest,
    VABActResponse,
    VABCall,
    VABGenerateResponse,
)


class VABService:
    def __init__(self, core: ServiceCore, chat: ChatService) -> None:
        self.core = core
        self.chat = chat

    async def vab_act(self, req: VABActRequest) -> VABActResponse:
        """One VAB turn: the harness's chat from the caller's turns, the model's reply
        post-processed and its call validated (scene-free checks, the harness's messages)."""
        env = {"VAB-OmniGibson-v0": "omnigibson", "VAB-Minecraft-v0": "minecraft"}.get(
            resolve_env(req.env).env_id.replace("-Real", "")
        )
        if env is None:
            raise WrongRoute(
                f"{req.env!r} is not a VisualAgentBench env (omnigibson, minecraft); "
                "EmbodiedBench envs are served by POST /act and /sessions"
            )
        start = time.perf_counter()
        obs = req.observation
        image = image_data_url(obs.image, self.core.settings.max_image_bytes)
        turns = [VABTurn(t.user_text, t.reply) for t in req.turns]
        messages = VABPromptBuilder(env).messages(turns, obs.text, image, obs.scene)
        o = req.options
        regex = (
            reply_regex(env, o.objects, o.rooms, o.items, max_line=o.max_text_length)
            if o.constrained
            else None
        )
        known = {
            k: v for k, v in (("objects", o.objects), ("rooms", o.rooms), ("items", o.items)) if v
        }
        context = PolicyContext(
            f"vab-{self.core.next_call()}",
            "",
            ActionSpace(()),
            (),
            len(turns),
            image is None,
            format=VAB_CALL,
            extra=VABContext(env, known),
        )
        render_s = time.perf_counter() - start
        model_start = time.perf_counter()
        generation = await self.core.policy.generate(
            GenerationRequest(
                messages,
                None,
                temperature=o.temperature,
                max_tokens=o.max_tokens,
                context=context,
                response_regex=regex,
            )
        )
        model_s = time.perf_counter() - model_start
        parse_start = time.perf_counter()
        usage = generation.usage
        route = "/vab/act"
        self.core.observe_generation(generation, model_s, route, VAB_CALL)
        try:
            reply = postprocess_reply(generation.text, env, o.repair)
        except ReplyTaskError as exc:  # the harness ends the sample as TASK_ERROR
            self.core.metrics.decisions.inc(route=route, format=VAB_CALL, status="task_error")
            return VABActResponse(
                reply=generation.text,
                call=None,
                error=str(exc),
                error_kind=exc.kind,
                terminate=True,
                raw_text=generation.text,
                usage=UsageRecord(**usage.__dict__) if usage else None,
                timings=TimingsOut(
                    model_s=model_s, runtime_s=render_s + time.perf_counter() - parse_start
                ),
            )
        pa = parse_action(reply, env)
        self.core.metrics.decisions.inc(
            route=route, format=VAB_CALL, status="ok" if pa.ok else "invalid_output"
        )
        if pa.kind is not None and not pa.ok:
            self.core.metrics.parse_errors.inc(route=route, format=VAB_CALL, kind=pa.kind)
        runtime_s = render_s + time.perf_counter() - parse_start
        self.core.metrics.runtime_seconds.inc(runtime_s, route=route)
        return VABActResponse(
            reply=reply,
            call=VABCall(name=pa.name, args=list(pa.args), action=pa.action)
            if pa.name is not None and pa.ok
            else None,
            error=pa.error,
            error_kind=pa.kind,
            deferred_error=pa.deferred_error,
            terminate=pa.terminate,
            raw_text=generation.text,
            usage=UsageRecord(**usage.__dict__) if usage else None,
            timings=TimingsOut(model_s=model_s, runtime_s=runtime_s),
        )

    async def prompt_string_completion(
        self, prompt: str, image: bytes | None, model: str | None = None
    ) -> VABGenerateResponse:
        """VAB's fine-tuned-agent protocol: a `prompt_string` prompt and one image in, the reply
        as `{"response": text}` out (`configs/agents/finetuned_agent.yaml`)."""
        from agent_runtime.formats.vab import prompt_string

        url = None
        if image:
            if len(image) > self.core.settings.max_image_bytes:
                limit = self.core.settings.max_image_bytes
                raise PayloadTooLarge(f"image is {len(image)} bytes; the limit is {limit}")
            url = "data:image/png;base64," + base64.b64encode(image).decode()
        try:
            messages = prompt_string.parse(prompt, url)
        except ConfigError as exc:
            raise BadRequest(str(exc)) from exc
        body = ChatCompletionBody(
            model=model or self.core.settings.served_model_names[0],
            messages=messages,
            temperature=0.0,
            max_tokens=512,
        )
        request, fmt = self.chat.request(body)
        generation, _ = await self.chat.generate(request, "/vab/generate", fmt)
        return VABGenerateResponse(response=generation.text)
