"""`http://HOST:PORT`: drive episodes through a remote policy server's session API.

The simulator runs here and the model there: each episode opens a session, every call sends the
actions executed since the previous one (and the current observation), and the reply's raw text
goes through the local parser like any model output.
"""

from __future__ import annotations

from typing import Any

import httpx

from agent_runtime.errors import BackendError
from agent_runtime.policies.base import Generation, GenerationRequest, Usage, require_context
from agent_runtime.policies.http_retry import request_with_retries


class RemotePolicy:
    name = "remote"

    def __init__(
        self,
        base_url: str,
        env: str,
        options: dict[str, Any] | None = None,
        api_key: str | None = None,
        timeout: float = 120.0,
        max_retries: int = 3,
        backoff: float = 0.5,
        transport: httpx.AsyncBaseTransport | None = None,
    ) -> None:
        headers = {"Authorization": f"Bearer {api_key}"} if api_key else {}
        self.name = f"remote({base_url})"
        self.env = env
        self.options = options or {}
        self.max_retries = max_retries
        self.backoff = backoff
        self._sessions: dict[str, tuple[str, int]] = {}  # episode id -> (session id, steps sent)
        self._client = httpx.AsyncClient(
            base_url=base_url.rstrip("/") + "/",
            headers=headers,
            timeout=timeout,
            transport=transport,
        )

    async def _call(self, method: str, path: str, body: Any = None) -> httpx.Response:
        return await request_with_retries(
            self._client,
            method,
            path,
            json=body,
            max_retries=self.max_retries,
            backoff=self.backoff,
        )

    async def generate(self, request: GenerationRequest) -> Generation:
        ctx = require_context(request, "remote")
        if ctx.episode_id not in self._sessions:
            created = await self._call(
                "POST",
                "sessions",
                {
                    "env": self.env,
                    "instruction": ctx.instruction,
                    "actions": list(ctx.actions),
                    "options": self.options,
                },
            )
            self._sessions[ctx.episode_id] = (created.json()["session_id"], 0)
        session_id, sent = self._sessions[ctx.episode_id]
        executed = [{"action_id": h.action_id, "feedback": h.feedback} for h in ctx.history[sent:]]
        observation = {"image": ctx.image_url, "text": ctx.observation_text}
        response = await self._call(
            "POST",
            f"sessions/{session_id}/act",
            {
                "executed": executed,
                "observation": {k: v for k, v in observation.items() if v is not None},
            },
        )
        self._sessions[ctx.episode_id] = (session_id, len(ctx.history))
        try:
            data = response.json()
            usage = data.get("usage")
            return Generation(text=str(data["raw_text"]), usage=Usage(**usage) if usage else None)
        except (ValueError, KeyError, TypeError) as exc:
            raise BackendError(
                f"unexpected reply from the policy server: {response.text[:300]}"
            ) from exc

    async def end_episode(self, episode_id: str) -> None:
        session = self._sessions.pop(episode_id, None)
        if session is not None:
            try:
                await self._client.delete(f"sessions/{session[0]}")
            except httpx.HTTPError:
                pass  # the server expires idle sessions anyway

    async def aclose(self) -> None:
        await self._client.aclose()
