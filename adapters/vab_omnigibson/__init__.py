"""Symbolic VAB-OmniGibson (`VAB-OmniGibson-v0`): the 181 VisualAgentBench test tasks."""
