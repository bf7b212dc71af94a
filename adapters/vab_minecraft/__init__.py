"""Symbolic VAB-Minecraft (`VAB-Minecraft-v0`): the 116 test tasks with the harness's recipes,
scripts and messages, and an inferred model of the STEVE-1 executor. See README.md."""
