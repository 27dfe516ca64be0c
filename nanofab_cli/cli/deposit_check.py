"""nanofab deposit-check: record whether a success left a vacancy, and whether the tip apex changed."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from nanofab_cli.cli import params
from nanofab_cli.cli.console import console, experiments_table, fail, say


@click.command("deposit-check")
@click.option("--tip", required=True, help="The tip whose last unconfirmed success to check.")
@click.option("--profiles", "profiles_root", type=click.Path(path_type=Path, file_okay=False),
              envvar="NANOFAB_PROFILES", default="profiles", show_default=True, help="Profiles root (or $NANOFAB_PROFILES).")
@click.option("--vacancy/--no-vacancy", default=None, help="For scripts: was the vacancy there?")
@click.option("--tip-changed", is_flag=True, default=None, help="For scripts: the tip apex changed (excludes the experiment).")
@click.option("--image", type=params.InputFile("image file", params.MAX_IMAGE_BYTES),
              help="The image of the layer, a regular file of at most 200 MB (path and SHA-256 are kept).")
@click.option("--note", type=params.OneLineText(params.MAX_NOTE_CHARS), help="A note (one line of text) to keep with the record.")
@click.option("--list", "list_only", is_flag=True, help="List every experiment of the tip with its state.")
def deposit_check(tip, profiles_root, vacancy, tip_changed, image, note, list_only) -> None:
    """Confirm the tip's last success after depositing the molecule and imaging the layer."""
    from nanofab_cli import deposit
    from nanofab_cli.store import ProfileError, TipStore

    try:
        store = TipStore.for_tip(profiles_root, tip)
        if not store.exists():
            raise deposit.DepositError(f"no such tip {tip!r} under {profiles_root} (no profile)")
        if list_only:
            console.print(experiments_table(tip, store.load()))
            return
        if image is not None:
            deposit.image_record(image)  # unreadable: say so before asking anything
        with store:
            memory = store.load()
            experiment = deposit.last_unconfirmed(memory)
            episode = deposit.success_episode(memory, experiment)
            where = episode["final_position"] if episode else None
            say(f"tip {tip}, experiment {experiment['number']}: success in episode {experiment['n']} "
                f"at {experiment.get('ended')}, final position {where} Å")
            if vacancy is None:  # ask, where there is someone to ask
                if not sys.stdin.isatty():
                    raise deposit.DepositError("no terminal to ask: pass --vacancy or --no-vacancy (and --tip-changed if it did)")
                vacancy = click.confirm("Is the vacancy there?")
                if tip_changed is None:
                    tip_changed = click.confirm("Did the tip apex change?", default=False)
            state = deposit.record(store, memory, experiment,
                                   deposit.Confirmation(vacancy, bool(tip_changed), image, note))
    except (ValueError, ProfileError) as exc:
        fail(str(exc))
    say(f"experiment {experiment['number']} of tip {tip}: {state}")
