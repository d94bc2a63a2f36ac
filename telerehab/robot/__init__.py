"""MuJoCo simulation of the rehabilitation cell."""
