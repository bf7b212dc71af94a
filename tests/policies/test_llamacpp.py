"""The llamacpp policy speaks llama-cpp-python's API as its docs and tests show (a fake module
with the same `Llama.create_chat_completion` interface here; the real one when installed)."""

from __future__ import annotations

import asyncio
import importlib.util
import json
import sys
import types

import jsonschema
import pytest

from agent_runtime.errors import MissingDependency
from agent_runtime.policies.base import GenerationRequest
from agent_runtime.policies.llamacpp import LlamaCppPolicy


class FakeLlama:
    instances: list[FakeLlama] = []

    def __init__(self, model_path, n_ctx, n_threads, seed, verbose):
        self.kwargs = dict(model_path=model_path, n_ctx=n_ctx, n_threads=n_threads, seed=seed)
        self.calls = []
        FakeLlama.instances.append(self)

    def tokenize(self, data, add_bos=True):
        return list(data)

    def create_chat_completion(self, **kwargs):
        self.calls.append(kwargs)
        return {
            "choices": [{"message": {"role": "assistant", "content": '{"answer": "alpha"}'}}],
            "usage": {"prompt_tokens": 7, "completion_tokens": 3},
        }


def test_requests_use_json_object_with_schema_and_one_thread(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "llama_cpp", types.SimpleNamespace(Llama=FakeLlama))
    model = tmp_path / "m.gguf"
    model.write_bytes(b"GGUF")
    policy = LlamaCppPolicy(str(model))
    schema = {
        "type": "object",
        "properties": {"answer": {"enum": ["alpha"]}},
        "required": ["answer"],
    }
    msgs = [
        {"role": "user", "content": [{"type": "text", "text": "a"}, {"type": "text", "text": "b"}]}
    ]
    gen = asyncio.run(policy.generate(GenerationRequest(msgs, schema, max_tokens=50)))
    llm = FakeLlama.instances[-1]
    assert llm.kwargs["n_threads"] == 1 and llm.kwargs["model_path"] == str(model)
    call = llm.calls[0]
    assert call["response_format"] == {"type": "json_object", "schema": schema}
    assert call["messages"] == [{"role": "user", "content": "ab"}] and call["max_tokens"] == 50
    assert json.loads(gen.text) == {"answer": "alpha"} and gen.usage.completion_tokens == 3
    assert gen.usage.cached_tokens == 0
    again = asyncio.run(
        policy.generate(
            GenerationRequest([{"role": "user", "content": "abc"}], schema, max_tokens=50)
        )
    )
    assert again.usage.cached_tokens == 2  # "ab" is shared with the previous request


@pytest.mark.skipif(
    importlib.util.find_spec("llama_cpp") is not None, reason="llama-cpp-python is installed"
)
def test_missing_llama_cpp_names_the_extra(tmp_path):
    with pytest.raises(MissingDependency, match=r"infuser-runtime\[llamacpp\]"):
        asyncio.run(
            LlamaCppPolicy(str(tmp_path / "x.gguf")).generate(
                GenerationRequest([{"role": "user", "content": "x"}])
            )
        )


@pytest.mark.skipif(
    importlib.util.find_spec("llama_cpp") is None, reason="llama-cpp-python is not installed"
)
@pytest.mark.filterwarnings("ignore")
def test_real_llama_cpp_with_the_embedded_model_is_constrained():
    from agent_runtime.actions import ActionSpace
    from agent_runtime.adapters.eb_habitat.data import load_data
    from agent_runtime.formats.eb.schemas import constrained_plan_schema

    actions = ActionSpace.of(load_data().action_names)
    schema = constrained_plan_schema(actions, language_only=True, max_text_length=60, max_items=4)
    policy = LlamaCppPolicy("smollm2")
    msg = [
        {"role": "user", "content": [{"type": "text", "text": "Plan: move the apple to the sofa."}]}
    ]
    gen = asyncio.run(policy.generate(GenerationRequest(msg, schema, max_tokens=300)))
    jsonschema.validate(json.loads(gen.text), schema)
