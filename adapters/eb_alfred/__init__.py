"""Symbolic EB-ALFRED built from the real ALFRED episodes, and the real-simulator wrapper."""

from agent_runtime.envinfo import EnvInfo

SPLITS = (
    "base",
    "common_sense",
    "complex_instruction",
    "spatial",
    "visual_appearance",
    "long_horizon",
)

ENVS = (
    EnvInfo("EB-Alfred-v0", __name__, "eb_alfred", SPLITS, 50,
            entry_point=f"{__name__}.env:AlfredEnv", aliases=("alfred",)),
    EnvInfo("EB-Alfred-Real-v0", __name__, "eb_alfred", SPLITS, 50,
            entry_point=f"{__name__}.real:RealAlfredEnv", aliases=("alfred-real",)),
)  # fmt: skip
