"""Loop clocks: real time with absolute deadlines, and lockstep simulated time."""
