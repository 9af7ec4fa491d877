"""Physiological measures of effort: surface EMG and metabolic cost (respirometry)."""
