"""The paper's authors' own agent, run unchanged on their own simulated corridor: the model-based experiment of issue 13.

    .venv/bin/python bench/authors_agent.py --source DIR VARIANT SEED [--max-episodes 150]

DIR is a checkout of the authors' published code (github.com/Maltimore/robotic_nanofabrication; its
`robotic_nanofabrication/` and `trajectories/` folders); VARIANT is one of its gridsearch names (default,
model_based, rupture_avoidance, both: Fig. 2D's baseline, model-based, rupture-avoidance and both). Their code
needs `ruamel.yaml` and `scipy` besides torch and numpy (for instance `pip install --target DIR/lib ruamel.yaml
scipy`, then PYTHONPATH=DIR/lib); nanofab does not depend on it and no test runs this script.

Nothing of their code is changed or copied. This script only: restores the numpy aliases (np.int, np.float,
np.bool) that numpy removed after their release; turns off the plots their agent draws after every episode (three
300-dpi figures); seeds numpy and torch; sets the variant's two settings from their own parameters.yaml; caps the
episodes; and runs one run of their `main` in a temporary folder. Their environment there is theirs
(`SophisticatedToyTrajectoryEnvironment`, the criterion our `drivers/simulated/corridor.py` implements, around
their recorded trajectory `trajectory_180125.txt`, of which our built-in trajectory is a knot table). It prints
one JSON line: the variant, seed, the episode of first success (n, counted from 1) or null, and the wall time.
One run takes minutes: their agent trains up to 2000 steps after each episode, one sample batch at a time.
Their loop stops once its episode counter (from 0) reaches the cap, so it runs one episode more than the cap.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import re
import sys
import tempfile
import time
from pathlib import Path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source", type=Path, required=True, help="a checkout of Maltimore/robotic_nanofabrication")
    parser.add_argument("variant", help="default, model_based, rupture_avoidance or both")
    parser.add_argument("seed", type=int)
    parser.add_argument("--max-episodes", type=int, default=150, help="give up after this many episodes (theirs: 150)")
    args = parser.parse_args()
    source = args.source.resolve()
    if not (source / "robotic_nanofabrication" / "main.py").is_file():
        parser.error(f"{source}: not a checkout of the authors' code (no robotic_nanofabrication/main.py)")

    import numpy as np

    for name, value in (("int", int), ("float", float), ("bool", bool)):
        if not hasattr(np, name):
            setattr(np, name, value)
    os.chdir(source)  # their code opens trajectories/ and robotic_nanofabrication/parameters.yaml relative to it
    sys.path.insert(0, str(source / "robotic_nanofabrication"))
    import torch
    from ruamel.yaml import YAML

    import agents.base_agent as base_agent  # theirs
    import main as their_main  # theirs

    torch.set_num_threads(1)
    base_agent.Agent.end_of_episode_plots = lambda self: None
    everything = dict(YAML().load((source / "robotic_nanofabrication" / "parameters.yaml").read_text()))
    params = dict(everything["default"])
    chosen = [c for c in everything["gridsearch"].values() if c["name"][0] == args.variant]
    if not chosen:
        parser.error(f"{args.variant!r}: not one of their variants "
                     f"({', '.join(c['name'][0] for c in everything['gridsearch'].values())})")
    params["model_based_sampling_ratio"] = chosen[0]["model_based_sampling_ratio"][0]
    params["train_temperature"] = chosen[0]["train_temperature"][0]
    params["stop_after_episode"] = args.max_episodes
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    with tempfile.TemporaryDirectory() as scratch:
        out = Path(scratch) / "run"
        out.mkdir()
        # Their gridsearch mode: no debug log, and the run is packed and removed at its end.
        params.update(output_path=str(out), gridsearch=True, gridsearch_results_path=str(out))
        started = time.perf_counter()
        log = Path(scratch) / "general_log.txt"
        handler = logging.FileHandler(log)
        logging.getLogger("general").addHandler(handler)
        their_main.main(params)
        wall = time.perf_counter() - started
        handler.close()
        ends = re.findall(r"END of episode (\d+) with measurement (\w+)", log.read_text())
    successes = [int(e) + 1 for e, outcome in ends if outcome == "success"]  # their episodes count from 0
    print(json.dumps({"variant": args.variant, "seed": args.seed, "max_episodes": args.max_episodes,
                      "n": successes[0] if successes else None, "episodes": len(ends), "wall_time_s": round(wall, 1)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
