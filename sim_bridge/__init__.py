"""The simulated autopilot, plant, simulated hardware backend and the paper's hook test bench."""

__all__: list[str] = []  # a namespace: import the modules themselves
