"""Bounded retries with exponential backoff for the HTTP-based policies."""

from __future__ import annotations

import asyncio
from typing import Any

import httpx

from agent_runtime.errors import BackendError, BackendTimeout

RETRY_STATUS = {408, 409, 429, 500, 502, 503, 504}


async def request_with_retries(
    client: httpx.AsyncClient,
    method: str,
    path: str,
    *,
    json: Any = None,
    max_retries: int = 3,
    backoff: float = 0.5,
) -> httpx.Response:
    """Send; retry transport errors and retryable statuses; raise BackendError on failure.

    Other 4xx fail at once (the request itself is wrong). The last failure decides between
    BackendTimeout and BackendError.
    """
    last_error = "no attempt made"
    timed_out = False
    for attempt in range(max_retries + 1):
        if attempt:
            await asyncio.sleep(backoff * 2 ** (attempt - 1))
        try:
            response = await client.request(method, path, json=json)
        except httpx.TimeoutException as exc:
            last_error, timed_out = f"{type(exc).__name__}: {exc}", True
            continue
        except httpx.HTTPError as exc:
            last_error, timed_out = f"{type(exc).__name__}: {exc}", False
            continue
        if response.status_code in RETRY_STATUS:
            last_error, timed_out = f"HTTP {response.status_code}: {response.text[:300]}", False
            continue
        if response.status_code >= 400:
            raise BackendError(
                f"HTTP {response.status_code} from {response.url}: {response.text[:500]}"
            )
        return response
    error = BackendTimeout if timed_out else BackendError
    raise error(f"{client.base_url} failed after {max_retries + 1} attempts: {last_error}")
