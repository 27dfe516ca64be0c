"""The `nanofab` command: thin click subcommands over the application."""

from __future__ import annotations

import sys

import click

from nanofab_cli import __version__
from nanofab_cli.cli.console import fail


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="nanofab")
def nanofab() -> None:
    """Autonomous removal of single molecules with a scanning probe microscope."""


def _register() -> None:
    from nanofab_cli.cli import calibrate, deposit_check, lift, report, simulate

    nanofab.add_command(calibrate.calibrate)
    nanofab.add_command(deposit_check.deposit_check)
    nanofab.add_command(lift.lift)
    nanofab.add_command(simulate.simulate)
    nanofab.add_command(report.report)


_register()


def main(argv: list[str] | None = None) -> None:
    """Console entry point: click's usage errors become one line and exit code 2."""
    try:
        nanofab.main(args=argv, prog_name="nanofab", standalone_mode=False)
    except click.exceptions.Abort:
        fail("aborted", code=130)
    except click.ClickException as exc:
        fail(exc.format_message(), code=exc.exit_code if exc.exit_code else 2)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
