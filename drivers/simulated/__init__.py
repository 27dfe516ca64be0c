"""Simulated instruments: the synthetic junction shared by `simulate` and the simulated microscope."""
