"""The operator's confirmation of a success: was the vacancy there, and did the tip apex change?

An agent's "success" only lifted a molecule onto the tip. The operator deposits it elsewhere and
images the layer: only a vacancy proves the removal, and a changed tip apex makes the experiment no
evidence about the agent. The record goes into the tip's profile as a new generation (atomic).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from nanofab_cli.files import read_regular_file
from nanofab_cli.store import TipMemory, TipStore, now_iso


class DepositError(ValueError):
    """Nothing to confirm, or an unusable image; the message says which."""


def experiment_state(experiment: dict[str, Any]) -> str:
    """unconfirmed, confirmed, rejected or excluded for a success; otherwise the experiment's own state."""
    confirmation = experiment.get("confirmation")
    if confirmation and confirmation.get("tip_changed"):
        return "excluded"
    if experiment["state"] != "success":
        return {"limit": "agent failure", "running": "running", "abandoned": "abandoned"}.get(
            experiment["state"], experiment["state"])
    if not confirmation:
        return "unconfirmed"
    return "confirmed" if confirmation["vacancy"] else "rejected"


def last_unconfirmed(memory: TipMemory) -> dict[str, Any]:
    for experiment in reversed(memory.experiments):
        if experiment["state"] == "success" and not experiment.get("confirmation"):
            return experiment
    raise DepositError(f"tip {memory.tip} has no unconfirmed success to check")


def success_episode(memory: TipMemory, experiment: dict[str, Any]) -> dict[str, Any] | None:
    for episode in reversed(memory.episodes):
        if episode["experiment"] == experiment["number"] and episode["outcome"] == "success":
            return episode
    return None


def image_record(path: Path) -> dict[str, str]:
    """The image's path and SHA-256; a FIFO or a device (/dev/zero) is refused before it is read."""
    try:
        data = read_regular_file(Path(path), follow_links=True)
    except OSError as exc:
        raise DepositError(f"{path}: cannot read the image ({exc.strerror})") from None
    return {"path": str(Path(path).resolve()), "sha256": hashlib.sha256(data).hexdigest()}


@dataclass(frozen=True)
class Confirmation:
    vacancy: bool
    tip_changed: bool
    image: Path | None = None
    note: str | None = None


def record(store: TipStore, memory: TipMemory, experiment: dict[str, Any], answer: Confirmation) -> str:
    """Store the confirmation of `experiment` (a new generation) and return its state."""
    experiment["confirmation"] = {
        "vacancy": bool(answer.vacancy),
        "tip_changed": bool(answer.tip_changed),
        "image": image_record(answer.image) if answer.image else None,
        "note": answer.note,
        "recorded": now_iso(),
    }
    store.save(memory)
    return experiment_state(experiment)
