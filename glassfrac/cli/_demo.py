"""`glassfrac demo`: the pipeline on embedded defaults, into a report folder."""

from __future__ import annotations

import click


@click.command("demo")
@click.option("-o", "--output", default="demo-output", show_default=True,
              type=click.Path(file_okay=False),
              help="Folder for the report and its files: a new or empty folder, or an earlier "
                   "demo's, whose demo files are replaced (its other files are kept).")
def demo_cmd(output):
    """Run the pipeline on embedded default inputs and write a report.

    Every output is written first into a temporary folder inside OUTPUT and moved into place
    only when the whole demo has run, so a failed run changes nothing. A folder holding files
    that are not an earlier demo's is refused.
    """
    from .._demo import run_demo

    report = run_demo(output)
    click.echo(f"report written to {report}")
