"""The ``glassfrac`` command line: one module per command, thin over the library."""

from __future__ import annotations

import click

from ._analyze import analyze_cmd
from ._calibrate import calibrate_cmd
from ._common import GlassfracGroup, use_compilation_cache
from ._demo import demo_cmd
from ._fracture import fracture_cmd
from ._generate import generate_cmd
from ._materials import materials_cmd
from ._predict import infer_speed_cmd, predict_cmd
from ._scene import scene_cmd

__all__ = ["cli", "main"]


@click.group(cls=GlassfracGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="glassfrac")
def cli():
    """glassfrac: break virtual glass the way real glass breaks."""
    use_compilation_cache()


# In the order of the data flow.
for _command in (materials_cmd, predict_cmd, infer_speed_cmd, generate_cmd, analyze_cmd,
                 calibrate_cmd, fracture_cmd, scene_cmd, demo_cmd):
    cli.add_command(_command)

main = cli
