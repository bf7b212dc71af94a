"""The EmbodiedBench service behind its routes: a stateless decision (`/act`) and sessions that
keep the history (`/sessions/*`); prompts rendered exactly as `agent-run` renders them, plans
parsed and validated by the same code. Nothing here blocks the event loop: an env's default
action list is read in a worker thread under a deadline, and a real simulator is never
started."""

from __future__ import annotations

import asyncio
import secrets
import time
from functools import lru_cache
from typing import Literal

from agent_runtime.actions import ActionSpace
from agent_runtime.envs import EnvInfo, make_env, resolve_env
from agent_runtime.errors import AgentRuntimeError, ConfigError
from agent_runtime.formats import JSON_PLAN, VAB_CALL
from agent_runtime.formats.eb.decision import (
    Decision,
    DecisionSettings,
    decide,
    render,
    response_schema,
)
from agent_runtime.formats.eb.harness_models import harness_profile
from agent_runtime.formats.eb.prompting import (
    ChatTurn,
    EBPromptBuilder,
    HistoryEntry,
    PromptOptions,
)
from agent_runtime.policies.base import PolicyContext
from agent_runtime.records import UsageRecord
from agent_runtime.serving.core import ENV_DEADLINE_S, IDEMPOTENCY_KEPT, ServiceCore, Session
from agent_runtime.serving.errors import StoreFull, WrongRoute
from agent_runtime.serving.images import image_data_url
from agent_runtime.wire import (
    ActOptions,
    ActRequest,
    ActResponse,
    Diagnostics,
    HistoryItem,
    Observation,
    PlanStep,
    SessionAct,
    SessionCall,
    SessionCreate,
    SessionCreated,
    SessionView,
    TimingsOut,
)


@lru_cache(maxsize=256)
def _builder(family: str, options: PromptOptions) -> EBPromptBuilder:
    return EBPromptBuilder(family, options)


@lru_cache(maxsize=32)
def default_actions(env_id: str) -> ActionSpace:
    """An env's action list from a reset of its symbolic simulator: the global list where the env
    has scene-specific extras (EB-ALFRED), since a request names no scene. Blocking: call it off
    the event loop."""
    if "-Real-" in env_id:
        raise ConfigError(f"{env_id} is a real simulator; the server never starts one")
    env = make_env(env_id)
    try:
        _, info = env.reset(seed=0)
        return ActionSpace.of(info.get("global_actions", info["actions"]))
    finally:
        env.close()


def eb_env(name: str) -> EnvInfo:
    """An EmbodiedBench env for the JSON-plan routes; VAB envs are sent to /vab/act."""
    info = resolve_env(name)
    if info.format == VAB_CALL:
        raise WrongRoute(
            f"{name!r} is a VisualAgentBench env ({info.env_id}); its calls are served by "
            "POST /vab/act (or /v1/chat/completions with the harness's own prompt), not the "
            "EmbodiedBench plan routes /act and /sessions"
        )
    return info


class EBService:
    def __init__(self, core: ServiceCore) -> None:
        self.core = core

    # -- resolution -------------------------------------------------------------------------------
    async def _episode(self, spec: ActRequest | SessionCreate) -> tuple[EnvInfo, ActionSpace]:
        info = eb_env(spec.env)
        if spec.actions is not None:
            return info, ActionSpace.of(spec.actions)
        source = eb_env(spec.action_space).env_id if spec.action_space else info.env_id
        try:
            actions = await asyncio.wait_for(
                asyncio.to_thread(default_actions, source), ENV_DEADLINE_S
            )
        except TimeoutError as exc:
            raise ConfigError(
                f"{source}'s default action list took over {ENV_DEADLINE_S:g} s; send 'actions'"
            ) from exc
        except AgentRuntimeError as exc:
            raise ConfigError(
                f"{source} has no default action list here; send 'actions' ({exc})"
            ) from exc
        return info, actions

    @staticmethod
    def _history(items: list[HistoryItem], actions: ActionSpace, where: str) -> list[HistoryEntry]:
        out = []
        for i, item in enumerate(items):
            if item.action is not None:
                action_id = actions.id_of(item.action)
                if action_id is None:
                    raise ConfigError(
                        f"{where}[{i}].action: {item.action!r} is not in the action list"
                    )
            else:
                action_id = int(item.action_id or 0)
                if action_id not in actions:
                    raise ConfigError(
                        f"{where}[{i}].action_id: {action_id} is outside 0..{actions.max_id}"
                    )
            out.append(HistoryEntry(action_id, item.feedback))
        return out

    # -- decisions --------------------------------------------------------------------------------
    async def _decide(
        self,
        info: EnvInfo,
        instruction: str,
        actions: ActionSpace,
        options: ActOptions,
        history: list[HistoryEntry],
        observation: Observation,
        turns: list[ChatTurn],
        episode_key: str,
        planner_step: int,
        route: str,
    ) -> tuple[Decision, ActResponse]:
        image = image_data_url(observation.image, self.core.settings.max_image_bytes)
        language_only = options.language_only or image is None
        harness_model = (
            options.harness_model
            or self.core.settings.harness_model
            or self.core.settings.served_model_names[0]
        )
        prompt_options = PromptOptions(
            variant=options.prompt,
            n_shot=options.n_shot,
            language_only=language_only,
            chat_history=options.chat_history,
            env_feedback=options.env_feedback,
            image_position=options.image_position,
            harness_model=harness_model,
        )
        prompt = render(
            _builder(info.prompt_family, prompt_options),
            instruction,
            actions,
            history,
            image,
            turns,
            observation.text,
        )
        schema_mode = options.response_schema
        if schema_mode == "generic" and not harness_profile(harness_model).sends_schema:
            schema_mode = "none"  # this route of EmbodiedBench's client sends no response_format
        schema = response_schema(
            schema_mode,
            actions,
            language_only,
            options.max_text_length,
            options.max_plan_items,
        )
        context = PolicyContext(
            episode_key,
            instruction,
            actions,
            tuple(history),
            planner_step,
            language_only,
            None,
            0,
            image_url=image,
            observation_text=observation.text,
            env_id=info.env_id,
        )
        settings = DecisionSettings(
            name_policy=options.name_policy,
            repair=options.repair,
            temperature=options.temperature,
            max_tokens=options.max_tokens,
            harness_model=harness_model,
        )
        decision = await decide(self.core.policy, prompt, schema, context, settings)
        self._observe(decision, route)
        return decision, self._response(decision, options)

    def _observe(self, d: Decision, route: str) -> None:
        m = self.core.metrics
        m.runtime_seconds.inc(d.runtime_s, route=route)
        self.core.observe_generation(d.generation, d.model_s, route, JSON_PLAN)
        status = "ok" if d.parsed.ok else ("empty_plan" if d.parsed.empty else "invalid_output")
        m.decisions.inc(route=route, format=JSON_PLAN, status=status)
        if d.parsed.error is not None and not d.parsed.empty:
            m.parse_errors.inc(route=route, format=JSON_PLAN, kind=d.parsed.error.kind)
        for repair in d.parsed.diagnostics.repairs:
            m.repairs.inc(route=route, repair=repair)

    @staticmethod
    def _response(d: Decision, options: ActOptions) -> ActResponse:
        parsed = d.parsed
        plan = parsed.plan
        fields = plan.fields if plan else {}
        usage = d.generation.usage
        status: Literal["ok", "empty_plan", "invalid_output"] = (
            "ok" if parsed.ok else ("empty_plan" if parsed.empty else "invalid_output")
        )
        return ActResponse(
            plan=[
                PlanStep(action_id=i, action_name=n)
                for i, n in zip(plan.action_ids, plan.action_names, strict=True)
            ]
            if plan
            else [],
            visual_state_description=fields.get("visual_state_description"),
            reasoning_and_reflection=fields.get("reasoning_and_reflection", ""),
            language_plan=fields.get("language_plan", ""),
            raw_text=d.generation.text,
            diagnostics=Diagnostics(
                status=status,
                error=str(parsed.error) if parsed.error else None,
                repairs=list(parsed.diagnostics.repairs),
                errors=list(parsed.diagnostics.errors),
                constrained=options.response_schema == "constrained",
                prompt_sha256=d.prompt.sha256,
            ),
            usage=UsageRecord(**usage.__dict__) if usage else None,
            timings=TimingsOut(model_s=d.model_s, runtime_s=d.runtime_s),
        )

    async def act(self, req: ActRequest) -> ActResponse:
        info, actions = await self._episode(req)
        history = self._history(req.history, actions, "history")
        _, response = await self._decide(
            info,
            req.instruction,
            actions,
            req.options,
            history,
            req.observation,
            [],
            f"act-{self.core.next_call()}",
            len(history),
            "/act",
        )
        return response

    async def create_session(self, req: SessionCreate, key: str | None = None) -> SessionCreated:
        self.core.expire()
        known = self.core.created.get(key) if key else None
        if known is not None and known in self.core.sessions:
            s = self.core.sessions[known]
            return SessionCreated(
                session_id=s.session_id,
                env=s.env.env_id,
                actions=list(s.actions),
                expires_in_s=self.core.settings.session_ttl_s,
            )
        if len(self.core.sessions) >= self.core.settings.max_sessions:
            raise StoreFull(
                f"too many open sessions ({self.core.settings.max_sessions}); delete some first"
            )
        info, actions = await self._episode(req)
        session_id = secrets.token_urlsafe(12)
        session = Session(session_id, info, req.instruction, actions, req.options)
        self.core.check_room(session.measure())
        self.core.sessions[session_id] = session
        self.core.account(session)
        if key:
            self.core.created[key] = session_id
            while len(self.core.created) > self.core.settings.max_sessions:
                self.core.created.popitem(last=False)
        return SessionCreated(
            session_id=session_id,
            env=info.env_id,
            actions=list(actions),
            expires_in_s=self.core.settings.session_ttl_s,
        )

    async def session_act(
        self, session_id: str, req: SessionAct, key: str | None = None
    ) -> ActResponse:
        s = self.core.session(session_id)
        async with s.lock:
            if key and key in s.replies:
                return s.replies[key]  # a retry of a call that already reached us
            grown = sum(len(h.feedback) + 16 for h in req.executed) + len(
                req.observation.image or ""
            )
            self.core.check_room(grown)
            history = s.history + self._history(req.executed, s.actions, "executed")
            decision, response = await self._decide(
                s.env,
                s.instruction,
                s.actions,
                s.options,
                history,
                req.observation,
                s.turns,
                session_id,
                len(s.calls),
                "/sessions/{session_id}/act",
            )
            s.history = history
            # Every reply stays in the conversation, usable or not (PL/vlm_planner.py:244-249).
            if s.options.chat_history:
                image = image_data_url(req.observation.image, self.core.settings.max_image_bytes)
                s.turns.append(ChatTurn(decision.prompt.text, image, decision.generation.text))
            s.calls.append(
                SessionCall(
                    prompt_sha256=decision.prompt.sha256,
                    raw_text=decision.generation.text,
                    status=response.diagnostics.status,
                    plan=response.plan,
                )
            )
            s.last_used_at = time.time()
            if key:
                s.replies[key] = response
                while len(s.replies) > IDEMPOTENCY_KEPT:
                    s.replies.popitem(last=False)
            self.core.account(s)
            return response

    def get_session(self, session_id: str) -> SessionView:
        s = self.core.session(session_id)
        return SessionView(
            session_id=s.session_id,
            env=s.env.env_id,
            instruction=s.instruction,
            actions=list(s.actions),
            options=s.options,
            history=[HistoryItem(action_id=h.action_id, feedback=h.feedback) for h in s.history],
            calls=s.calls,
            created_at=s.created_at,
            last_used_at=s.last_used_at,
        )

    def delete_session(self, session_id: str) -> None:
        self.core.session(session_id)
        self.core.drop(session_id)
