"""`glassfrac demo`: the pipeline on embedded defaults, into a report folder."""

from __future__ import annotations

import click


@click.command("demo")
@click.option("-o", "--output", default="demo-output", show_default=True,
              type=click.Path(file_okay=False), help="Folder for the report and its files.")
def demo_cmd(output):
    """Run the pipeline on embedded default inputs and write a report."""
    from .._demo import run_demo

    report = run_demo(output)
    click.echo(f"report written to {report}")
