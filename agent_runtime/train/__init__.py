"""`agent-train`: supervised fine-tuning on what `agent-synth` writes (extra `train`).

Only `trainer.py` imports the training library (TRL), and only when training starts.
"""
