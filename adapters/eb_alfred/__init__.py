"""Symbolic EB-ALFRED built from the real ALFRED episodes, and the real-simulator wrapper."""
