"""VisualAgentBench (VAB-OmniGibson, VAB-Minecraft): the one-call-per-turn chat format."""
