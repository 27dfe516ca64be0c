"""`python bench/same_results.py BEFORE.json AFTER.json`: do two `simulate` results files hold the same runs?

Every run's n, episode lengths, ruptures and success trajectory, and the showcase run's trajectories and
snapshots, are compared value for value; wall times are left out (they are measured, not computed).
Keys that only AFTER has (a field added on purpose) are listed and allowed; anything else that differs
is listed, and the exit code is 1. Used to show that a change of structure left the results alone.
"""

from __future__ import annotations

import json
import sys
from typing import Any


def without_wall_times(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: without_wall_times(v) for k, v in value.items() if "wall_time" not in k}
    if isinstance(value, list):
        return [without_wall_times(v) for v in value]
    return value


def differences(before: Any, after: Any, path: str = "") -> tuple[list[str], list[str]]:
    """(what differs, keys only `after` has), each as a list of JSON paths with a note."""
    differ: list[str] = []
    added: list[str] = []
    if isinstance(before, dict) and isinstance(after, dict):
        for key, value in before.items():
            if key not in after:
                differ.append(f"{path}.{key}: only in the first file")
            else:
                d, a = differences(value, after[key], f"{path}.{key}")
                differ += d
                added += a
        added += [f"{path}.{key}" for key in after if key not in before]
    elif isinstance(before, list) and isinstance(after, list):
        if len(before) != len(after):
            differ.append(f"{path}: {len(before)} entries against {len(after)}")
        for i, (x, y) in enumerate(zip(before, after)):
            d, a = differences(x, y, f"{path}[{i}]")
            differ += d
            added += a
    elif before != after:
        differ.append(f"{path}: {str(before)[:60]} against {str(after)[:60]}")
    return differ, added


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__.splitlines()[0], file=sys.stderr)
        return 2
    before, after = (without_wall_times(json.load(open(p))) for p in argv)
    differ, added = differences(before, after)
    for line in (differ + [f"{a}: added" for a in added])[:40]:
        print(line)
    print("same runs" if not differ else f"different: {len(differ)} difference(s)",
          f"({len(added)} key(s) added)" if added else "")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
