"""nanofab lift: lift one molecule with the tip's agent, episode after episode, keeping what it learns."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from nanofab_cli.agent.kinds import KINDS as KIND_NAMES
from nanofab_cli.cli import params
from nanofab_cli.cli.console import LiftDisplay, console, fail, lift_summary_table, say
from nanofab_cli.cli.stopping import end, quiet_observer, quietly, silence_terminal, stopped_line, with_where_left


class TerminalOperator:
    """Asks at the terminal what to do after a pause."""

    def choose(self, reason, last_episode):
        try:
            say(f"paused: {reason}. The tip is at the origin and everything is saved (Ctrl-C again: stop).")
            choices = ["resume", "quit"] + (["discard"] if last_episode else [])
            if last_episode:
                say(f"  discard = forget episode {last_episode['episode']} ({last_episode['outcome']} "
                    f"after {last_episode['steps']} steps), e.g. because the tip apex changed")
            return click.prompt("resume, discard or quit?", type=click.Choice(choices), default="resume")
        except click.exceptions.Abort:  # end of input (Ctrl-D, a closed stdin): nobody to answer
            return "quit"
        except OSError:  # the terminal is gone
            silence_terminal()
            return "quit"


class ScriptOperator:
    """Without a terminal nothing waits for an answer: the flag decides, else a safe stop."""

    def __init__(self, on_pause: str):
        self.on_pause = on_pause

    def choose(self, reason, last_episode):
        quietly(lambda: console.print(f"paused: {reason}; no terminal to ask, so: {self.on_pause}", markup=False))
        return self.on_pause


@click.command()
@click.option("--tip", required=True, help="The tip's name; its memory lives in <profiles>/tips/<TIP>/.")
@click.option("--agent", type=click.Choice(["pretrained", "fresh"]),
              help="Start the tip from the shipped pretrained agent of its kind (P) or a fresh one (R). "
                   "Without it the tip continues its own memory.")
@click.option("--replace-memory", is_flag=True, help="Allow --agent to replace an existing memory without asking.")
@click.option("--agent-kind", type=click.Choice(list(KIND_NAMES)),
              help="The kind of a new memory's agent: q-network (the paper's, the default for a new tip) or "
                   "corridor-planner (plans a path through the corridor it believes in). A tip keeps its kind.")
@click.option("--profiles", "profiles_root", type=click.Path(path_type=Path, file_okay=False),
              envvar="NANOFAB_PROFILES", default="profiles", show_default=True, help="Profiles root (or $NANOFAB_PROFILES).")
@click.option("--station", type=params.STATION,
              help="Station configuration of real instruments; without it, the simulated microscope.")
@click.option("--trajectory", type=params.TRAJECTORY,
              help="Simulated microscope: corridor around this recorded trajectory (x y z in Å).")
@click.option("--tip-strength", type=params.TIP_STRENGTH, default=1.0, show_default=True,
              help="Simulated microscope: multiplies both hose radii.")
@params.tip_transform_options(prefix="Simulated microscope: ")
@params.nonstationarity_options(prefix="Simulated microscope: ")
@click.option("--seed", type=params.SEED, default=0, show_default=True, help="Makes a simulated lift repeatable.")
@click.option("--max-episodes", type=params.EPISODES, default=150, show_default=True,
              help="Episodes before the experiment counts as an agent failure.")
@click.option("--log", "log_path", type=params.AppendFile(),
              help="Append every step as JSON lines (a regular file, or a new one in an existing folder).")
@click.option("--dry-run", is_flag=True, help="Real instruments: log every command that would be sent, send none.")
@click.option("--on-pause", type=click.Choice(["quit", "resume", "discard"]), default="quit", show_default=True,
              help="Without a terminal: what a pause does.")
def lift(tip, agent, replace_memory, agent_kind, profiles_root, station, trajectory, tip_strength, turn_degrees, mirror,
         bend_degrees, steepness, tip_changes, drift, seed, max_episodes, log_path, dry_run, on_pause) -> None:
    """Lift one molecule out of the layer with the tip's agent (one experiment of several episodes)."""
    from drivers.errors import DriverError
    from drivers.signals import stop_signals
    from drivers.simulated.corridor import TrajectoryError
    from nanofab_cli.episode import session
    from nanofab_cli.episode.engine import Interrupts
    from nanofab_cli.store import ProfileError

    interactive = sys.stdin.isatty() and sys.stdout.isatty()
    request = session.LiftRequest(tip, profiles_root, agent, replace_memory, station, trajectory, tip_strength,
                                  turn_degrees, mirror, bend_degrees, steepness, seed, max_episodes, log_path, dry_run,
                                  tip_changes=tip_changes, drift=drift, agent_kind=agent_kind)
    try:
        target = session.station_for(request)
        if station is None:
            changing = "" if target.nonstationarity is None else f"; {target.nonstationarity.describe()}"
            console.print(f"lift: on the simulated microscope (no --station given; {target.tip.describe()}{changing}; "
                          f"seed {seed})", markup=False)
        try:
            opened = session.open_tip(request)
        except session.MemoryExistsError as exc:
            if not interactive:
                raise
            click.confirm(f"{exc}. Replace it?", abort=True)
            opened = session.open_tip(session.LiftRequest(**{**request.__dict__, "replace_memory": True}))
    except (ValueError, TrajectoryError, ProfileError, DriverError) as exc:
        fail(str(exc))
    for note in opened.notes:
        say(note)
    # From here on every stop signal (Ctrl-C, SIGTERM, SIGHUP, SIGQUIT) is a request the engine takes at
    # its next checkpoint; none ends the process where it stands. They stay routed so until the exit:
    # one that comes after the run has ended changes nothing.
    interrupts = Interrupts()
    operator = TerminalOperator() if interactive else ScriptOperator(on_pause)
    display = LiftDisplay(tip, max_episodes, live=console.is_terminal)
    with stop_signals(interrupts.on_signal):
        quietly(display.__enter__)
        try:
            summary = session.run_lift(request, opened, target, operator, interrupts, [quiet_observer(display.update)])
        except DriverError as exc:
            summary, problem, code = None, f"nanofab: error: {with_where_left(exc)} (the profile of tip {tip} is intact)", 3
        except ProfileError as exc:  # a save that failed (a full disk): the generation before it is current
            summary, problem, code = None, f"nanofab: error: {exc}", 2
        finally:
            quietly(display.__exit__, None, None, None)
        if summary is None:
            end(problem, code=code)
        quietly(lambda: console.print(lift_summary_table(summary)))
        line = None
        if summary.stop_signal is not None:
            kept = (f"the memory of tip {tip} is left as it was (a dry run)" if dry_run
                    else f"tip {tip}'s profile is saved; run the same command to resume")
            line = stopped_line(summary.stop_signal, f"{summary.where_left or 'the tip is at the origin'} and {kept}")
        elif summary.where_left:
            quietly(lambda: console.print(f"lift: {summary.where_left}", markup=False, soft_wrap=True))
        end(line, {"success": 0, "limit": 1}.get(summary.outcome, 3))
