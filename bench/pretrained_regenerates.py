"""The shipped pretrained agents are made by their documented commands: run them again and compare every file byte for byte.

    .venv/bin/python bench/pretrained_regenerates.py [--kind q-network|corridor-planner] [--keep DIR]

For each shipped pretrained agent (SHIPPED_AGENTS: the paper's P-agent in profiles/pretrained/, the corridor
planner's in profiles/pretrained-corridor-planner/; `--kind` one of them) it runs `nanofab simulate` with its
command (the one the README documents, `make pretrained`) into a temporary folder (or DIR/<folder>), prints
its wall and CPU time and whether each file equals the shipped one's; exits 1 if any differs. It also checks
that the shipped profile records those settings. The same command
made twice gives the same bytes (tests/benchmark/test_pretrained.py); a pretraining on several tips
(`--pretrain-tips`) likewise (tests/benchmark/test_pretrain_tips.py). Timings are printed, never asserted.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class ShippedAgent:
    """A pretrained agent shipped in profiles/, and the command that makes it."""

    folder: Path
    command: tuple[str, ...]
    """`nanofab <command> --save-agent profiles/<folder>` makes it (README, Makefile)."""
    recorded: dict[str, Any]
    """What the shipped profile's settings (experiments[0].settings) must say of the command."""


SHIPPED_AGENTS = {
    "q-network": ShippedAgent(ROOT / "profiles" / "pretrained", ("simulate", "--runs", "4", "--seed", "0"),
                              {"tips": "single", "runs": 4, "seed": 0, "agent": "both", "pretrain_tips": None}),
    "corridor-planner": ShippedAgent(ROOT / "profiles" / "pretrained-corridor-planner",
                                     ("simulate", "--agent", "plan", "--runs", "4", "--seed", "0"),
                                     {"tips": "single", "runs": 4, "seed": 0, "agent": "plan", "pretrain_tips": None}),
}


def files_of(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def recorded_settings_differ(agent: ShippedAgent) -> dict[str, Any]:
    """The settings the shipped profile records otherwise than its command says (empty: none)."""
    meta = agent.folder / (agent.folder / "CURRENT").read_text().strip() / "meta.yaml"
    recorded = yaml.safe_load(meta.read_text())["experiments"][0]["settings"] or {}
    return {key: recorded.get(key) for key, value in agent.recorded.items() if recorded.get(key) != value}


def regenerates(kind: str, agent: ShippedAgent, keep: Path | None) -> bool:
    wrong = recorded_settings_differ(agent)
    if wrong:
        print(f"profiles/{agent.folder.name}/ records other settings than the documented command: {wrong}")
        return False
    with tempfile.TemporaryDirectory() as scratch:
        target = (keep or Path(scratch)) / agent.folder.name
        command = [sys.executable, "-m", "nanofab_cli", *agent.command, "--save-agent", str(target)]
        print("nanofab " + " ".join(agent.command) + f" --save-agent {target}")
        started, before = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run(command, check=True, cwd=ROOT, stdin=subprocess.DEVNULL)
        wall, after = time.perf_counter() - started, resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        shipped, made = files_of(agent.folder), files_of(target)
    print(f"wall time {wall:.1f} s, CPU {cpu:.1f} s")
    differ = sorted(name for name in shipped.keys() | made.keys() if shipped.get(name) != made.get(name))
    for name in sorted(shipped.keys() | made.keys()):
        print(f"  {name}: {'differs' if name in differ else 'same bytes'}")
    print(f"the shipped pretrained {kind} agent regenerates exactly" if not differ else f"{len(differ)} file(s) differ")
    return not differ


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kind", choices=sorted(SHIPPED_AGENTS), help="only this kind's shipped agent (default: every one)")
    parser.add_argument("--keep", type=Path, help="write the regenerated agents into this folder (kept) instead of a temporary one")
    args = parser.parse_args()
    kinds = [args.kind] if args.kind else list(SHIPPED_AGENTS)
    results = [regenerates(kind, SHIPPED_AGENTS[kind], args.keep) for kind in kinds]
    return 0 if all(results) else 1


if __name__ == "__main__":
    sys.exit(main())
