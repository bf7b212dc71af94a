"""`openai`: any OpenAI-compatible chat-completions server over httpx.

Sends `response_format={"type": "json_schema", "json_schema": {"name", "schema"}}` as
EmbodiedBench does; retries transport errors, 408/409/429 and 5xx with exponential backoff up
to `max_retries`; other 4xx fail at once. Failures surface as `BackendError`.
"""

from __future__ import annotations

from typing import Any

import httpx

from agent_runtime.errors import BackendError
from agent_runtime.policies.base import Generation, GenerationRequest, Usage
from agent_runtime.policies.http_retry import request_with_retries


class OpenAIPolicy:
    name = "openai"

    def __init__(
        self,
        model: str,
        base_url: str,
        api_key: str | None = None,
        timeout: float = 120.0,
        max_retries: int = 3,
        backoff: float = 0.5,
        send_schema: bool = True,
        transport: httpx.AsyncBaseTransport | None = None,
    ) -> None:
        if not model:
            raise BackendError("the openai policy needs --model NAME")
        if not base_url:
            raise BackendError(
                "the openai policy needs --base-url URL (e.g. http://127.0.0.1:8000/v1)"
            )
        headers = {"Authorization": f"Bearer {api_key}"} if api_key else {}
        self.model = model
        self.max_retries = max_retries
        self.backoff = backoff
        self.send_schema = send_schema
        self._client = httpx.AsyncClient(
            base_url=base_url.rstrip("/") + "/",
            headers=headers,
            timeout=httpx.Timeout(timeout, connect=min(timeout, 10.0)),
            transport=transport,
        )

    def payload(self, request: GenerationRequest) -> dict[str, Any]:
        body: dict[str, Any] = {
            "model": self.model,
            "messages": request.messages,
            "temperature": request.temperature,
            "max_tokens": request.max_tokens,
        }
        if self.send_schema and request.response_schema is not None:
            body["response_format"] = {
                "type": "json_schema",
                "json_schema": {"name": request.schema_name, "schema": request.response_schema},
            }
        if self.send_schema and request.response_regex is not None:
            # vLLM's OpenAI server (>= 0.11) takes the regex as `structured_outputs`; only sent
            # for `--schema constrained`, since other servers reject the field.
            body["structured_outputs"] = {"regex": request.response_regex}
        return body

    async def generate(self, request: GenerationRequest) -> Generation:
        response = await request_with_retries(
            self._client,
            "POST",
            "chat/completions",
            json=self.payload(request),
            max_retries=self.max_retries,
            backoff=self.backoff,
        )
        return _generation(response)

    async def aclose(self) -> None:
        await self._client.aclose()


def _generation(response: httpx.Response) -> Generation:
    try:
        data = response.json()
        message = data["choices"][0]["message"]
        text = message.get("content") or ""
    except (ValueError, KeyError, IndexError, TypeError) as exc:
        raise BackendError(f"unexpected chat-completions reply: {response.text[:300]}") from exc
    raw_usage = data.get("usage") or {}
    details = raw_usage.get("prompt_tokens_details") or {}
    usage = Usage(
        prompt_tokens=int(raw_usage.get("prompt_tokens") or 0),
        completion_tokens=int(raw_usage.get("completion_tokens") or 0),
        cached_tokens=int(details.get("cached_tokens") or 0),
    )
    return Generation(text=str(text), usage=usage if raw_usage else None)
