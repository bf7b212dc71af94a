"""The policy server's FastAPI app: one service core under the protocol routers, the gateway
middleware, error mapping, and `agent-serve` (building the policy and starting its engine in
the serving loop before the port opens).

    agent-serve --policy random --port 8000
    agent-serve --policy vllm --model /path/to/checkpoint      # one in-process engine

Every policy `agent-run` accepts is servable with the same flags (`agent_runtime.options`). An
in-process engine is loaded, and its start-up probe run, before the port opens; every route
shares it, so concurrent requests overlap inside the engine.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import socket
import sys
from collections.abc import AsyncIterator, Awaitable, Callable
from contextlib import asynccontextmanager

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from agent_runtime import __version__, logs
from agent_runtime.cli_args import command_parser, parse_command
from agent_runtime.errors import (
    AgentRuntimeError,
    BackendError,
    BackendTimeout,
    ConfigError,
    MissingDependency,
    PromptTemplateError,
)
from agent_runtime.options import ServeOptions
from agent_runtime.policies import make_policy
from agent_runtime.policies.base import Policy, start_policy
from agent_runtime.serving import routes_eb, routes_openai, routes_ops, routes_vab
from agent_runtime.serving.chat import ChatService
from agent_runtime.serving.core import ServiceCore, ServiceSettings
from agent_runtime.serving.eb import EBService
from agent_runtime.serving.errors import BadRequest, NotFound, PayloadTooLarge, StoreFull
from agent_runtime.serving.http import Middleware, error_response
from agent_runtime.serving.settings import ServerSettings, settings_from_options
from agent_runtime.serving.vab import VABService
from agent_runtime.wire import ErrorResponse

__all__ = [
    "ServerSettings",
    "create_app",
    "main",
    "parse_serve_options",
    "parser",
    "serve",
    "settings_from_options",
]


def create_app(settings: ServerSettings | None = None, policy: Policy | None = None) -> FastAPI:
    """The ASGI app. `policy` overrides `settings.policy` (tests inject fakes; `agent-serve`
    passes the policy it has already started)."""
    settings = settings or ServerSettings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        built = policy or make_policy(
            settings.policy, inject_failures=settings.inject_failures, **settings.policy_options
        )
        names = settings.served_model_names or (
            str(settings.policy_options.get("model") or built.name),
        )
        core = ServiceCore(
            built,
            ServiceSettings(
                served_model_names=tuple(names),
                tighten_schema=settings.tighten_schema,
                session_ttl_s=settings.session_ttl_s,
                max_sessions=settings.max_sessions,
                max_session_bytes=settings.max_session_bytes,
                max_image_bytes=settings.max_image_bytes,
                harness_model=settings.harness_model,
            ),
        )
        app.state.service = core
        app.state.eb = EBService(core)
        app.state.chat = ChatService(core)
        app.state.vab = VABService(core, app.state.chat)
        try:
            await start_policy(built)  # loads an engine and runs its probe; idempotent
            core.model_loaded = True
            yield
        finally:
            await core.aclose()

    app = FastAPI(
        title="infuser-runtime policy server",
        version=__version__,
        description="Validated embodied plans from an INFUSER-style policy: /act, sessions, and an "
        "OpenAI-compatible chat-completions route for EmbodiedBench and VisualAgentBench.",
        lifespan=lifespan,
        responses={
            401: {"model": ErrorResponse},
            413: {"model": ErrorResponse},
            422: {"model": ErrorResponse},
            429: {"model": ErrorResponse},
            502: {"model": ErrorResponse},
            504: {"model": ErrorResponse},
        },
    )
    for module in (routes_ops, routes_eb, routes_vab, routes_openai):
        app.include_router(module.router)
    app.state.settings = settings
    app.state.routes = app.router.routes
    _install_error_handlers(app)
    app.add_middleware(Middleware, state=app.state)
    return app


def _install_error_handlers(app: FastAPI) -> None:
    mapping: list[tuple[type[Exception], int, str]] = [
        (NotFound, 404, "not_found"),
        (PayloadTooLarge, 413, "payload_too_large"),
        (BadRequest, 400, "invalid_request_error"),
        (StoreFull, 429, "store_full"),
        (BackendTimeout, 504, "backend_timeout"),
        (BackendError, 502, "backend_error"),
        (MissingDependency, 501, "not_available"),
        (ConfigError, 422, "invalid_request_error"),
        (PromptTemplateError, 500, "prompt_error"),
        (AgentRuntimeError, 500, "runtime_error"),
    ]

    def handler(status: int, kind: str) -> Callable[[Request, Exception], Awaitable[JSONResponse]]:
        async def handle(request: Request, exc: Exception) -> JSONResponse:
            return error_response(status, str(exc), kind)

        return handle

    for exc_type, status, kind in mapping:
        app.add_exception_handler(exc_type, handler(status, kind))

    async def invalid(request: Request, exc: Exception) -> JSONResponse:
        errors = exc.errors() if isinstance(exc, RequestValidationError) else []
        fields = [
            {"loc": list(e.get("loc", ())), "msg": e.get("msg", ""), "type": e.get("type", "")}
            for e in errors
        ]
        message = (
            "; ".join(f"{'.'.join(map(str, f['loc']))}: {f['msg']}" for f in fields)
            or "invalid request"
        )
        return JSONResponse(
            {
                "error": {"message": message, "type": "invalid_request_error", "code": 422},
                "detail": fields,
            },
            status_code=422,
        )

    app.add_exception_handler(RequestValidationError, invalid)


# -- CLI ----------------------------------------------------------------------------------------


# -- agent-serve --------------------------------------------------------------------------------
def parser() -> argparse.ArgumentParser:
    return command_parser(
        "agent-serve",
        "Serve a policy over HTTP: /act, sessions, /vab/*, /v1/chat/completions.",
        ServeOptions,
    )


def parse_serve_options(argv: list[str] | None = None) -> ServeOptions:
    return parse_command(parser(), ServeOptions, argv)


def _check_port(host: str, port: int) -> None:
    if port == 0:
        return
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except OSError as exc:
        raise ConfigError(f"--host {host!r} cannot be resolved: {exc}") from exc
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(address)
        except OSError as exc:
            raise ConfigError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from exc


async def serve(settings: ServerSettings, host: str, port: int) -> int:
    """Build and start the policy (engine load, probes) in the serving loop, then serve."""
    try:
        import uvicorn
    except ImportError as exc:
        raise MissingDependency("uvicorn", "server") from exc
    policy = make_policy(
        settings.policy, inject_failures=settings.inject_failures, **settings.policy_options
    )
    try:
        await start_policy(policy)
    except AgentRuntimeError as exc:
        await policy.aclose()
        print(f"agent-serve: error: the backend is not usable: {exc}", file=sys.stderr)
        return 2
    app = create_app(settings, policy=policy)
    config = uvicorn.Config(app, host=host, port=port, log_level="warning", access_log=False)
    await uvicorn.Server(config).serve()
    return 0


def main(argv: list[str] | None = None) -> int:
    try:
        options = parse_serve_options(argv)
        settings = settings_from_options(options)
        if options.openapi:
            sys.stdout.write(json.dumps(create_app(settings).openapi(), indent=1, sort_keys=True))
            sys.stdout.write("\n")
            return 0
        _check_port(options.host, options.port)
        logs.configure(options.log_level, options.log_json, fmt="%(message)s")
        return asyncio.run(serve(settings, options.host, options.port))
    except AgentRuntimeError as exc:
        print(f"agent-serve: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
