"""`llamacpp`: a GGUF model through llama-cpp-python (extra `llamacpp`, compiled from source).

llama-cpp-python 0.3.x honours a JSON schema only as `response_format={"type": "json_object",
"schema": ...}` (a `json_schema` request is silently unconstrained), enforces `enum`, const pairs,
`maxItems` and `maxLength`, and ignores `minimum`/`maximum`, which the constrained schema never
uses. One thread by default: its OpenMP threads collapse under CPU contention.
"""

from __future__ import annotations

import asyncio
import logging
from typing import Any

from agent_runtime.errors import BackendError, MissingDependency
from agent_runtime.models import gguf_path, is_embedded
from agent_runtime.policies.base import Generation, GenerationRequest, Usage
from agent_runtime.policies.vllm_backend import _text_and_images


class LlamaCppPolicy:
    name = "llamacpp"

    def __init__(self, model: str, n_ctx: int = 8192, n_threads: int = 1, seed: int = 0) -> None:
        self.model_name = model
        self.n_ctx, self.n_threads, self.seed = n_ctx, n_threads, seed
        self._llm: Any = None
        self._lock = asyncio.Lock()
        self._previous: list[int] = []  # token ids of the previous request's messages
        self._warned_regex = False
        self.name = f"llamacpp({model})"

    def _load(self) -> Any:
        try:
            from llama_cpp import Llama
        except ImportError as exc:
            raise MissingDependency("llama-cpp-python", "llamacpp") from exc
        path = str(gguf_path(self.model_name)) if is_embedded(self.model_name) else self.model_name
        return Llama(
            model_path=path,
            n_ctx=self.n_ctx,
            n_threads=self.n_threads,
            seed=self.seed,
            verbose=False,
        )

    def _complete(self, request: GenerationRequest) -> dict[str, Any]:
        chat, images = _text_and_images(request.messages)
        if images:
            raise BackendError(
                "the llamacpp backend serves text models; this request carries images"
            )
        kwargs: dict[str, Any] = {
            "messages": chat,
            "temperature": request.temperature,
            "max_tokens": request.max_tokens,
        }
        if request.response_schema is not None:
            kwargs["response_format"] = {"type": "json_object", "schema": request.response_schema}
        result: dict[str, Any] = self._llm.create_chat_completion(**kwargs)
        # llama.cpp keeps the evaluated tokens and reuses their common prefix with the next
        # request; it does not report it, so count it from token ids of the message texts.
        text = "\n".join(str(m["content"]) for m in chat)
        ids = list(self._llm.tokenize(text.encode("utf-8"), add_bos=False))
        shared = 0
        for a, b in zip(ids, self._previous, strict=False):
            if a != b:
                break
            shared += 1
        self._previous = ids
        result["_shared_prefix_tokens"] = shared
        return result

    async def generate(self, request: GenerationRequest) -> Generation:
        if request.response_regex is not None and not self._warned_regex:
            # llama.cpp constrains by GBNF grammars / JSON schemas only; the VAB reply regex is
            # not translated, so VAB decoding through this backend is unconstrained.
            logging.getLogger(__name__).warning(
                "llama.cpp cannot enforce the VAB reply regex; decoding is unconstrained"
            )
            self._warned_regex = True
        async with self._lock:  # one Llama object is not safe to share between threads
            if self._llm is None:
                self._llm = await asyncio.to_thread(self._load)
            try:
                out = await asyncio.to_thread(self._complete, request)
            except (BackendError, MissingDependency):
                raise
            except Exception as exc:
                raise BackendError(
                    f"llama.cpp generation failed: {type(exc).__name__}: {exc}"
                ) from exc
        usage = out.get("usage") or {}
        return Generation(
            text=str(out["choices"][0]["message"].get("content") or ""),
            usage=Usage(
                int(usage.get("prompt_tokens", 0)),
                int(usage.get("completion_tokens", 0)),
                int(out.get("_shared_prefix_tokens", 0)),
            ),
        )

    def describe(self) -> dict[str, Any]:
        return {"backend": "llamacpp", "model": self.model_name, "constrained_verified": None}

    async def aclose(self) -> None:
        self._llm = None
