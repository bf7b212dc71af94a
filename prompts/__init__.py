"""Prompt templates and in-context examples, shipped as package data."""
