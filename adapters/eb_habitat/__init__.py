"""Symbolic EB-Habitat (EmbodiedBench Language Rearrangement) and the real-simulator wrapper."""
