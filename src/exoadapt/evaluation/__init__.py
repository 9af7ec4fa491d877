"""Evaluation of the trained networks against baselines (DESIGN section 5)."""
