"""Therapist-side process: the haptic master and its simulated operator."""
