"""A content-addressed cache around any policy: the same request never reaches the model twice."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from agent_runtime.policies.base import Generation, GenerationRequest, Policy, Usage


class CachedPolicy:
    def __init__(self, inner: Policy, directory: Path) -> None:
        self.inner = inner
        self.name = inner.name
        self.directory = directory
        self.hits = 0
        self.misses = 0

    def key(self, request: GenerationRequest) -> str:
        blob = json.dumps(
            {
                "policy": self.inner.name,
                "model": getattr(self.inner, "model", None),
                "messages": request.messages,
                "schema": request.response_schema,
                "temperature": request.temperature,
                "max_tokens": request.max_tokens,
            },
            sort_keys=True,
            ensure_ascii=False,
        )
        return hashlib.sha256(blob.encode()).hexdigest()

    async def generate(self, request: GenerationRequest) -> Generation:
        key = self.key(request)
        path = self.directory / key[:2] / f"{key}.json"
        if path.exists():
            self.hits += 1
            data = json.loads(path.read_text(encoding="utf-8"))
            usage = Usage(**data["usage"]) if data.get("usage") else None
            return Generation(text=data["text"], usage=usage, metadata={"cached": True})
        self.misses += 1
        generation = await self.inner.generate(request)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        usage_dict = generation.usage.__dict__ if generation.usage else None
        tmp.write_text(json.dumps({"text": generation.text, "usage": usage_dict}), encoding="utf-8")
        os.replace(tmp, path)
        return generation

    async def aclose(self) -> None:
        await self.inner.aclose()
