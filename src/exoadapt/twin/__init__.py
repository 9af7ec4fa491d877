"""The digital twin's wearer and the per-subject study run on it."""
