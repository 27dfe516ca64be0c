"""nanofab report: tables, JSON and the paper's figures from a simulate results file (or from tips)."""

from __future__ import annotations

from pathlib import Path

import click

from nanofab_cli.cli.console import confirmation_table, console, fail, report_table, say, tip_class_table


@click.command()
@click.argument("arguments", nargs=-1, metavar="[RESULTS.json | TIP...]")
@click.option("--tip", help="Report the experiments of this tip (from its profile).")
@click.option("--tips", is_flag=True, help="The arguments are tip names, reported side by side: --tips D E F.")
@click.option("--out", type=click.Path(path_type=Path, file_okay=False), help="Write the figures (PNG) into this folder.")
@click.option("--profiles", "profiles_root", type=click.Path(path_type=Path, file_okay=False),
              envvar="NANOFAB_PROFILES", default="profiles", show_default=True, help="Profiles root of the tips.")
@click.option("--format", "output_format", type=click.Choice(("table", "json")), default="table", show_default=True,
              help="Rich tables, or the statistics as JSON on stdout.")
def report(arguments, tip, tips, out, profiles_root, output_format) -> None:
    """Statistics and figures of a `nanofab simulate` results file, or of real tips."""
    from nanofab_cli.report import build
    from nanofab_cli.report.groups import ReportError

    try:
        stats, figures = build.run(arguments, tip, tips, out, profiles_root)
    except ReportError as exc:
        fail(str(exc))
    if output_format == "json":
        click.echo(build.as_json(stats, figures))
        return
    console.print(report_table(build.table_rows(stats), title=f"Episodes to success, {stats.source}",
                               group_label=stats.group_label))
    if stats.tip_classes is not None:
        console.print(tip_class_table(stats.tip_classes, title=f"By tip class, {stats.source}"))
    states = stats.settings.get("confirmation_states") if stats.group_label == "tip" else None  # tips only
    if states:
        console.print(confirmation_table(states))
    for path in figures:
        say(f"figure written to {path}")
    for note in stats.notes:
        say(note)
