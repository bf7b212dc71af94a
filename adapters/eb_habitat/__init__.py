"""Symbolic EB-Habitat (EmbodiedBench Language Rearrangement) and the real-simulator wrapper."""

from agent_runtime.envinfo import EnvInfo

SPLITS = (
    "base",
    "common_sense",
    "complex_instruction",
    "spatial_relationship",
    "visual_appearance",
    "long_horizon",
)

ENVS = (
    EnvInfo("EB-Habitat-v0", __name__, "eb_habitat", SPLITS, 50,
            entry_point=f"{__name__}.env:HabitatEnv", aliases=("habitat",)),
    EnvInfo("EB-Habitat-Real-v0", __name__, "eb_habitat", SPLITS, 50,
            entry_point=f"{__name__}.real:RealHabitatEnv", aliases=("habitat-real",)),
)  # fmt: skip
