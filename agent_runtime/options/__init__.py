"""The options of each command as pydantic models: the one source of the CLI flags (and their
`--help` defaults), of the `config.json` a run writes, of `--config FILE`, and of the server's
settings.

Models are flat (one field per flag) and composed from groups, so `agent-run` and `agent-serve`
share the policy and engine fields by construction. Field metadata (`json_schema_extra`):
`flag` overrides the flag name, `saved=False` keeps a field out of `config.json` (secrets and
per-invocation fields), `resume="free"` lets a resumed run change it.
"""

from agent_runtime.options.fields import (
    LOCAL_ENGINES,
    MAX_EPISODES,
    DecodingFields,
    LogFields,
    NamePolicyName,
    PolicyFields,
    PromptFields,
    SchemaMode,
    expand_base_urls,
)
from agent_runtime.options.prompt import PromptCommandOptions
from agent_runtime.options.run import RunOptions
from agent_runtime.options.serve import ServeOptions
from agent_runtime.options.synth import SynthOptions
from agent_runtime.options.train import TrainOptions

__all__ = [
    "LOCAL_ENGINES",
    "MAX_EPISODES",
    "DecodingFields",
    "LogFields",
    "NamePolicyName",
    "PolicyFields",
    "PromptCommandOptions",
    "PromptFields",
    "RunOptions",
    "SchemaMode",
    "ServeOptions",
    "SynthOptions",
    "TrainOptions",
    "expand_base_urls",
]
