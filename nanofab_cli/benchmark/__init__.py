"""The agent benchmark: many simulated runs of lifting agents at once, on simulated tips (the `simulate` command).

Not to be confused with `drivers/simulated/`, the simulated instruments (a tip, its junction, a
microscope), which this package uses through `drivers/simulated/tip.py` as the lift engine does.
"""
