"""nanofab simulate: benchmark agents on the synthetic lifting task (paper Fig. 2D)."""

from __future__ import annotations

from pathlib import Path

import click

from nanofab_cli.cli.console import SimulationProgress, console, fail, variant_table

AGENT_CHOICES = ("both", "model-based", "rupture-avoidance", "baseline", "all")


@click.command()
@click.option("--runs", type=click.IntRange(min=1), default=80, show_default=True, help="Independent runs per agent.")
@click.option("--agent", "agent", type=click.Choice(AGENT_CHOICES), default="both", show_default=True,
              help="Agent variant; 'all' runs the four variants of Fig. 2D.")
@click.option("--trajectory", type=click.Path(path_type=Path, dir_okay=False),
              help="Recorded successful trajectory (columns x y z in Å) to build the corridor around.")
@click.option("--tip-strength", type=click.FloatRange(min=0, min_open=True), default=1.0, show_default=True,
              help="Multiplies both hose radii: strong tips above 1, weak below.")
@click.option("--max-episodes", type=click.IntRange(min=1), default=150, show_default=True,
              help="A run that has not succeeded after this many episodes is an agent failure.")
@click.option("--seed", type=int, default=0, show_default=True, help="The same seed gives the same results.")
@click.option("--shards", type=click.IntRange(min=1), default=2, show_default=True,
              help="Split the runs into this many independent batches, run in parallel on up to as many cores. "
                   "The results depend on --seed and --shards only, never on the machine.")
@click.option("--paper-target", is_flag=True,
              help="Train on the paper's Expected-SARSA target as it is, not clipped to the returns the task can give.")
@click.option("--out", type=click.Path(path_type=Path, dir_okay=False), help="Write the results file (JSON) here.")
@click.option("--save-agent", type=click.Path(path_type=Path, file_okay=False),
              help="Save the first run to succeed as a pretrained agent (profile folder), e.g. profiles/pretrained.")
def simulate(runs, agent, trajectory, tip_strength, max_episodes, seed, shards, paper_target, out, save_agent) -> None:
    """Run many independent agents at once against the synthetic corridor task."""
    from drivers.signals import Stopped
    from drivers.simulated.corridor import TrajectoryError
    from nanofab_cli.simulation import job

    try:
        settings = job.SimulateSettings(runs, agent, trajectory, tip_strength, max_episodes, seed, shards,
                                        bounded_target=not paper_target)
        corridor = job.build_corridor(settings)
        if out is not None:
            job.check_writable(out)
        if save_agent is not None and len(settings.variants) != 1:
            raise ValueError("--save-agent needs a single --agent variant, not all")
    except (TrajectoryError, ValueError) as exc:
        fail(str(exc))
    source = "built-in trajectory" if trajectory is None else str(trajectory)
    console.print(f"simulate: {runs} run(s) of {agent}, corridor around the {source}, tip strength {tip_strength:g}, seed {seed}")
    try:
        with SimulationProgress(settings.variants, runs) as on_progress:
            outcome = job.run(settings, corridor, on_progress, save_agent_to=save_agent)
    except Stopped as stop:  # any stop signal: the workers are stopped, nothing is written
        fail(f"aborted: {stop}; nothing was written", code=130)
    console.print(variant_table(outcome.table_rows(), title=f"Episodes to success, {runs} runs (Fig. 2D)"))
    if out is not None:
        outcome.save(out)
        console.print(f"results written to {out}")
    if save_agent is not None:
        if outcome.saved_agent:
            console.print(f"pretrained agent written to {save_agent}")
        else:
            fail(f"no run succeeded, so no agent was written to {save_agent}", code=1)
