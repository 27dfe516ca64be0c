"""Many simulated runs of the lifting agent at once (the `simulate` job)."""
