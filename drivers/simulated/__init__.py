"""Simulated instruments: the tip and its corridor (shared by `simulate` and the simulated microscope), the junction."""
