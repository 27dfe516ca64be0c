"""nanofab simulate: benchmark agents on the synthetic lifting task (paper Fig. 2D)."""

from __future__ import annotations

from pathlib import Path

import click

from nanofab_cli.agent.kinds import VARIANTS
from nanofab_cli.cli import params
from nanofab_cli.cli.console import SimulationProgress, console, fail, say, variant_table

AGENT_CHOICES = VARIANTS + ("all",)


@click.command()
@click.option("--runs", type=params.Count(1), default=80, show_default=True,
              help="Independent runs per agent (bounded by the machine's memory; the limit is said when exceeded).")
@click.option("--agent", "agent", type=click.Choice(AGENT_CHOICES), default="both", show_default=True,
              help="Agent variant: the paper's four of Fig. 2D (both, its reference, is the default), or plan, the "
                   "corridor planner; 'all' runs the four variants of Fig. 2D.")
@click.option("--trajectory", type=params.TRAJECTORY,
              help="Recorded successful trajectory (columns x y z in Å) to build the corridor around.")
@click.option("--tip-strength", type=params.TIP_STRENGTH, default=1.0, show_default=True,
              help="Multiplies both hose radii: strong tips above 1, weak below.")
@params.tip_transform_options()
@click.option("--tips", type=params.TIPS, default="single", show_default=True,
              help="single: every run lifts with the tip above. population: each run its own tip, drawn with its "
                   "seed (any turn, mirrored half the time, bend within ±120°, steepness 0.7-1.3, strength 0.8-1.2; "
                   "unsolvable tips drawn again). FILE: a population from the ranges of that YAML file. The "
                   "transforms and --tip-strength describe the single tip and cannot be combined with a population.")
@params.nonstationarity_options()
@click.option("--max-episodes", type=params.EPISODES, default=150, show_default=True,
              help="A run that has not succeeded after this many episodes is an agent failure.")
@click.option("--seed", type=params.SEED, default=0, show_default=True, help="The same seed gives the same results.")
@click.option("--shards", type=params.Count(1, params.MAX_SHARDS), default=2, show_default=True,
              help="Split the runs into this many independent batches, run in parallel on up to as many cores. "
                   "The results depend on --seed and --shards only, never on the machine.")
@click.option("--bounded-target/--paper-target", "bounded_target", default=None,
              help="Train every Q-agent on the Expected-SARSA target clipped to the returns the task can give, or "
                   "on the paper's target as it is. Default: each variant's own (see the README's agent section).")
@click.option("--agent-option", "agent_options", type=params.NamedSetting(), multiple=True,
              help="A setting of the agent's configuration, by its name in the README (repeatable), e.g. "
                   "particles=1024 for plan or gamma=0.95 for the Q-agents; recorded in the results file.")
@click.option("--out", type=click.Path(path_type=Path, dir_okay=False), help="Write the results file (JSON) here.")
@click.option("--save-agent", type=click.Path(path_type=Path, file_okay=False),
              help="Save the first run to succeed as a pretrained agent (profile folder), e.g. profiles/pretrained.")
@click.option("--pretrain-tips", type=params.Count(1), metavar="K",
              help="With --save-agent and a population: ONE agent lifts the tips of runs 0..K-1 in turn, each until "
                   "it succeeds or reaches --max-episodes, its memory carried from tip to tip; the agent after the "
                   "last tip is saved. Takes the place of --runs and --shards.")
def simulate(runs, agent, trajectory, tip_strength, turn_degrees, mirror, bend_degrees, steepness, tips,
             tip_changes, drift, max_episodes, seed, shards, bounded_target, agent_options, out, save_agent,
             pretrain_tips) -> None:
    """Run many independent agents at once against the synthetic corridor task."""
    from drivers.signals import Stopped, stop_signals
    from drivers.simulated.corridor import TrajectoryError
    from nanofab_cli.benchmark import campaign

    if pretrain_tips is not None:
        runs, shards = _pretraining_counts(pretrain_tips, save_agent)
    try:
        settings = campaign.SimulateSettings(runs, agent, trajectory, tip_strength, max_episodes, seed, shards,
                                             bounded_target=bounded_target, turn_degrees=turn_degrees,
                                             mirror=mirror, bend_degrees=bend_degrees, steepness=steepness,
                                             tips="single" if tips == "single" else "population",
                                             tip_ranges=tips if isinstance(tips, Path) else None,
                                             tip_changes=tip_changes, drift=drift, pretrain_tips=pretrain_tips,
                                             agent_options=tuple(agent_options))
        if out is not None:
            campaign.check_writable(out)
        if save_agent is not None and len(settings.variants) != 1:
            raise ValueError("--save-agent needs a single --agent variant, not all")
        if save_agent is not None:
            campaign.check_writable(Path(save_agent) / "CURRENT")  # the profile's pointer file, written last
        settings.check_capacity()
        if settings.tips == "population":
            say(f"simulate: drawing the tips of {runs} run(s) from the population (each checked for a path to 14 Å)")
        with stop_signals(_stop):  # drawing 200 tips takes a minute: a stop signal then ends it as during the runs
            tip = campaign.campaign_tips(settings)
    except (TrajectoryError, ValueError) as exc:  # TipRangesError, UnsolvableRangesError are ValueErrors
        fail(str(exc))
    except Stopped as stop:
        fail(f"aborted: {stop}; nothing was written", code=130)
    source = "built-in trajectory" if trajectory is None else str(trajectory)
    if pretrain_tips is not None:
        say(f"simulate: one {agent} agent pretrained on the population's tips of runs 0..{runs - 1} in turn, "
            f"around the {source} ({tip.redraws} unsolvable tip(s) drawn again), seed {seed}")
    elif isinstance(tip, campaign.PopulationTips):
        say(f"simulate: {runs} run(s) of {agent}, each with its own tip of the population around the {source} "
            f"({tip.redraws} unsolvable tip(s) drawn again), seed {seed}")
    elif tip.transformed:
        say(f"simulate: {runs} run(s) of {agent}, {tip.describe()} (around the {source}), seed {seed}")
    else:
        say(f"simulate: {runs} run(s) of {agent}, corridor around the {source}, tip strength {tip_strength:g}, seed {seed}")
    if settings.agent_options:
        say("simulate: agent options " + ", ".join(f"{name}={value}" for name, value in settings.agent_options))
    model = settings.nonstationarity()
    if model is not None:
        say(f"simulate: the tips change and drift: {model.describe()}")
    try:
        with SimulationProgress(settings.variants, runs) as on_progress:
            outcome = campaign.run(settings, tip, on_progress, save_agent_to=save_agent)
    except Stopped as stop:  # any stop signal: the workers are stopped, nothing is written
        fail(f"aborted: {stop}; nothing was written", code=130)
    console.print(variant_table(outcome.table_rows(), title=f"Episodes to success, {runs} runs (Fig. 2D)"))
    not_written = None if out is None else _write_results(outcome, out)
    if save_agent is not None and outcome.saved_agent:
        say(f"pretrained agent written to {save_agent}")
    if not_written:
        fail(not_written)
    if save_agent is not None and not outcome.saved_agent:
        fail(f"no run succeeded, so no agent was written to {save_agent}", code=1)


def _pretraining_counts(pretrain_tips: int, save_agent: Path | None) -> tuple[int, int]:
    """--pretrain-tips K: the runs (K, whose tips are lifted) and shards (1) of the pretraining, or one line and exit 2."""
    context = click.get_current_context()
    given = [f"--{name}" for name in ("runs", "shards")
             if context.get_parameter_source(name) is not click.core.ParameterSource.DEFAULT]
    if given:
        fail(f"--pretrain-tips K trains one agent on the tips of runs 0..K-1, so it cannot be combined with "
             f"{' or '.join(given)}")
    if save_agent is None:
        fail("--pretrain-tips makes a pretrained agent: give the folder to write it to with --save-agent DIR")
    return pretrain_tips, 1


def _stop(signum: int) -> None:
    from drivers.signals import Stopped

    raise Stopped(signum)


def _write_results(outcome, out: Path) -> str | None:
    """Write the results to `out`; if that fails (a disk filled up during the run), keep them elsewhere.

    Returns None when `out` was written, else the error line, which says where the results went: a new
    file in $TMPDIR or the current folder, or, if nothing can be written, stdout (printed here).
    """
    import json

    from nanofab_cli.benchmark.results import write_results_elsewhere

    try:
        outcome.save(out)
    except OSError as exc:
        problem = f"{out}: the results could not be written ({exc.strerror or exc.__class__.__name__})"
        document = outcome.document()
        elsewhere = write_results_elsewhere(document, out)
        if elsewhere is not None:
            return f"{problem}; they were written to {elsewhere} instead"
        click.echo(json.dumps(document))
        return f"{problem}, nor anywhere else; they were printed on stdout above"
    say(f"results written to {out}")
    return None
