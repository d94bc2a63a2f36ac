"""Benchmarks behind ``telerehab bench``: figures printed beside a same-run baseline."""
