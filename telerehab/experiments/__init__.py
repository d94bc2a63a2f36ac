"""Experiments: scripted runs and the studies built on them."""
