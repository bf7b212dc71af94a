"""Symbolic VAB-OmniGibson (`VAB-OmniGibson-v0`): the 181 VisualAgentBench test tasks."""

from agent_runtime.envinfo import EnvInfo
from agent_runtime.formats.names import VAB_CALL

# One test set (OGS/task/tasks.txt: 181 tasks).
ENVS = (
    EnvInfo("VAB-OmniGibson-v0", __name__, "vab_omnigibson", ("test",), 181, VAB_CALL,
            entry_point=f"{__name__}.env:OmniGibsonEnv", aliases=("omnigibson",)),
    EnvInfo("VAB-OmniGibson-Real-v0", __name__, "vab_omnigibson", ("test",), 181, VAB_CALL,
            entry_point="agent_runtime.adapters.vab_real:RealOmniGibsonEnv",
            aliases=("omnigibson-real",)),
)  # fmt: skip
