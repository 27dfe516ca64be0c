"""The pretrained agent (the paper's P-agent): an agent that has solved the simulated task once."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from nanofab_cli.agent.interface import LiftingAgent
from nanofab_cli.store import TipMemory, save_pretrained


class FirstSuccess:
    """Keeps the agent of the first run to succeed (the earliest episode; the lowest run among equals).

    Shards report their successes one shard after another, so the order of the calls decides nothing.
    """

    def __init__(self) -> None:
        self.run: int | None = None
        self.agent: LiftingAgent | None = None
        self._rank: tuple[int, int] | None = None

    def __call__(self, run: int, agent: LiftingAgent) -> None:
        rank = (int(agent.episodes[0]), run)
        if self._rank is None or rank < self._rank:
            self.run, self.agent, self._rank = run, agent, rank


def save_agent(folder: Path, keeper: FirstSuccess, settings: dict[str, Any]) -> bool:
    """Train the kept agent once more on its success (as `lift` does) and write it as a profile; False if none."""
    if keeper.agent is None:
        return False
    keeper.agent.train()
    provenance = {
        "number": 0,
        "state": "success",
        "n": int(keeper.agent.episodes[0]),
        "started": None,
        "ended": None,  # no times: the same command on the same code writes the same bytes
        "source": f"nanofab simulate, run {keeper.run}",
        "settings": settings,
        "confirmation": None,
    }
    memory = TipMemory(tip="pretrained", agent_state=keeper.agent.state_dict(), agent_kind=keeper.agent.kind,
                       experiments=[provenance], origin="pretrained", created=None)
    save_pretrained(Path(folder), memory)
    return True
