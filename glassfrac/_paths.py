"""Output folders: the checks a command makes before it writes anything into one."""

from __future__ import annotations

import os
from pathlib import Path

from ._errors import GlassfracError


def check_output_folder(outdir: str | Path, label: str, example: str) -> Path:
    """``outdir`` as a Path, refusing an empty name (the current folder, by accident), a file,
    a path under a file, and a folder (or the nearest existing parent of a new one) that cannot
    be written to. ``label`` names the folder in the messages ("output folder"); ``example``
    is a name to suggest."""
    if not str(outdir):
        raise GlassfracError(f"{label}: expected a folder name, got ''; give one, such as "
                             f"{example!r}")
    outdir = Path(outdir)
    if outdir.exists() and not outdir.is_dir():
        raise GlassfracError(f"{label} {str(outdir)!r} is a file; give a folder")
    existing = outdir
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise GlassfracError(f"cannot create {label} {str(outdir)!r}: {str(existing)!r} is a "
                             "file, not a folder; give another folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise GlassfracError(f"cannot write into {str(existing)!r} (permission denied); give "
                             f"another {label}")
    return outdir
