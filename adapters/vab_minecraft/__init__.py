"""Symbolic VAB-Minecraft (`VAB-Minecraft-v0`): the 116 test tasks with the harness's recipes,
scripts and messages, and an inferred model of the STEVE-1 executor. See README.md."""

from agent_runtime.envinfo import EnvInfo
from agent_runtime.formats.names import VAB_CALL

# One test set (formated_tasks_v1.3.json: 116 tasks).
ENVS = (
    EnvInfo("VAB-Minecraft-v0", __name__, "vab_minecraft", ("test",), 116, VAB_CALL,
            entry_point=f"{__name__}.env:MinecraftEnv", aliases=("minecraft",)),
    EnvInfo("VAB-Minecraft-Real-v0", __name__, "vab_minecraft", ("test",), 116, VAB_CALL,
            entry_point="agent_runtime.adapters.vab_real:RealMinecraftEnv",
            aliases=("minecraft-real",)),
)  # fmt: skip
