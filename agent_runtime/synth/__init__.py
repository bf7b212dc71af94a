"""INFUSER data synthesis (paper §2.1–2.2, appendix G/I): expert trajectories from the
simulators, reasoning annotations, executed failure injections, recovery reasoning, and the
training examples of eqs. 5–9 exported for LLaMA-Factory and OpenAI fine-tuning."""
