"""The simulated autopilot, plant, simulated hardware backend and the paper's hook test bench."""
