"""The exploration policy (paper section 5): models, expert, imitation and reinforcement learning,
baselines, the policy node."""
