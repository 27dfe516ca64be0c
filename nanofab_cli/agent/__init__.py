"""The lifting agents (paper Methods): libraries with a leading run dimension that do no I/O.

`interface.LiftingAgent` is what the simulation, the lift engine and the pretrained loader use of an
agent; `kinds` is the registry of agent kinds (the paper's Q-agent is `q-network`, in `learner`).
Importing this package loads no torch: the registry, the variants and the configuration are read
by `simulate --help` and by the report without it; `Agent` (the Q-agent) is imported on first use.
"""

from nanofab_cli.agent.config import AgentConfig, variant_config
from nanofab_cli.agent.kinds import DEFAULT_KIND, KINDS, VARIANTS, AgentKind

__all__ = ["VARIANTS", "KINDS", "DEFAULT_KIND", "AgentKind", "AgentConfig", "variant_config", "Agent"]


def __getattr__(name: str):
    # `from nanofab_cli.agent import Agent` keeps working; only it loads torch, and only when asked for.
    if name == "Agent":
        from nanofab_cli.agent.learner import Agent

        return Agent
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
