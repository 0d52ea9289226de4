"""Trainer package (issue 3): PPO training of the in-betweening policy; needs torch."""
