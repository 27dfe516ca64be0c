"""Everything that talks to an instrument, real or simulated. Imports nothing from nanofab_cli."""
