"""Teleoperation sessions: each side's per-tick logic, link ports, the loop, one-process runs."""
