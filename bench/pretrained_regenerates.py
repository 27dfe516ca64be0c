"""The shipped P-agent is made by its documented command: run it again and compare every file byte for byte.

    .venv/bin/python bench/pretrained_regenerates.py [--keep DIR]

Runs `nanofab simulate` with PRETRAINING_COMMAND (the command the README documents, `make pretrained`) into
a temporary folder (or DIR), prints its wall and CPU time and whether each file equals profiles/pretrained/'s;
exits 1 if any differs. It also checks that the shipped profile records those settings. The same command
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
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = ROOT / "profiles" / "pretrained"
PRETRAINING_COMMAND = ["simulate", "--runs", "4", "--seed", "0"]
"""`nanofab simulate ... --save-agent profiles/pretrained` makes the shipped P-agent (README, Makefile)."""
RECORDED = {"tips": "single", "runs": 4, "seed": 0, "agent": "both", "pretrain_tips": None}
"""What the shipped profile's settings (experiments[0].settings) must say of the command above."""


def files_of(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keep", type=Path, help="write the regenerated agent here (kept) instead of a temporary folder")
    args = parser.parse_args()
    settings = yaml.safe_load((SHIPPED / (SHIPPED / "CURRENT").read_text().strip() / "meta.yaml").read_text())
    recorded = settings["experiments"][0]["settings"] or {}
    wrong = {key: recorded.get(key) for key, value in RECORDED.items() if recorded.get(key) != value}
    if wrong:
        print(f"profiles/pretrained/ records other settings than the documented command: {wrong}")
        return 1
    with tempfile.TemporaryDirectory() as scratch:
        target = args.keep or Path(scratch) / "pretrained"
        command = [sys.executable, "-m", "nanofab_cli", *PRETRAINING_COMMAND, "--save-agent", str(target)]
        print("nanofab " + " ".join(PRETRAINING_COMMAND) + f" --save-agent {target}")
        started, before = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run(command, check=True, cwd=ROOT, stdin=subprocess.DEVNULL)
        wall, after = time.perf_counter() - started, resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        shipped, made = files_of(SHIPPED), files_of(target)
    print(f"wall time {wall:.1f} s, CPU {cpu:.1f} s")
    differ = sorted(name for name in shipped.keys() | made.keys() if shipped.get(name) != made.get(name))
    for name in sorted(shipped.keys() | made.keys()):
        print(f"  {name}: {'differs' if name in differ else 'same bytes'}")
    print("the shipped P-agent regenerates exactly" if not differ else f"{len(differ)} file(s) differ")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
