"""nanofab: autonomous removal of single molecules with an SPM and a reinforcement-learning agent."""

__version__ = "0.1.0"
