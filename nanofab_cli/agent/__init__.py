"""The lifting agent (paper Methods): a library with a leading run dimension; it does no I/O."""

from nanofab_cli.agent.config import VARIANTS, AgentConfig, variant_config
from nanofab_cli.agent.learner import Agent

__all__ = ["VARIANTS", "AgentConfig", "variant_config", "Agent"]
