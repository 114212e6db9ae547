"""GRPO fine-tuning of the text-to-motion LM with TRL (the stage `accelerate launch grpo_finetune.py` runs)."""
