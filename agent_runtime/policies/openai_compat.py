"""`openai`: any OpenAI-compatible chat-completions server over httpx.

Sends `response_format={"type": "json_schema", "json_schema": {"name", "schema"}}` as
EmbodiedBench does; retries transport errors, 408/409/429 and 5xx with exponential backoff up
to `max_retries`; other 4xx fail at once. Failures surface as `BackendError`.
"""

from __future__ import annotations

import asyncio
from typing import Any

import httpx

from agent_runtime.errors import BackendError
from agent_runtime.policies.base import Generation, GenerationRequest, Usage

RETRY_STATUS = {408, 409, 429, 500, 502, 503, 504}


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
        return body

    async def generate(self, request: GenerationRequest) -> Generation:
        body = self.payload(request)
        last_error = "no attempt made"
        for attempt in range(self.max_retries + 1):
            if attempt:
                await asyncio.sleep(self.backoff * 2 ** (attempt - 1))
            try:
                response = await self._client.post("chat/completions", json=body)
            except httpx.HTTPError as exc:
                last_error = f"{type(exc).__name__}: {exc}"
                continue
            if response.status_code in RETRY_STATUS:
                last_error = f"HTTP {response.status_code}: {response.text[:300]}"
                continue
            if response.status_code >= 400:
                raise BackendError(
                    f"HTTP {response.status_code} from {response.url}: {response.text[:500]}"
                )
            return _generation(response)
        raise BackendError(
            f"model server failed after {self.max_retries + 1} attempts: {last_error}"
        )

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
