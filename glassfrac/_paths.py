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


def temp_folder(outdir: Path, prefix: str) -> Path:
    """A new temporary folder inside ``outdir`` for a run to write into before it moves its
    outputs into place, named ``<prefix><host>-<pid>-...`` (see :func:`_host_tag`). Folders of
    that prefix that an earlier run on this host left behind when it was killed (its process is
    gone) are removed first; those of runs still going, or of other hosts sharing the folder,
    are kept."""
    import re
    import shutil
    import tempfile

    host = _host_tag()
    mine = re.compile(re.escape(f"{prefix}{host}-") + r"(\d+)-")
    if os.name == "posix":  # os.kill(pid, 0) only asks on POSIX (on Windows it would kill)
        for entry in outdir.glob(f"{prefix}{host}-*"):
            m = mine.match(entry.name)
            if m and entry.is_dir() and not _alive(int(m.group(1))):
                shutil.rmtree(entry, ignore_errors=True)
    return Path(tempfile.mkdtemp(prefix=f"{prefix}{host}-{os.getpid()}-", dir=outdir))


def _host_tag() -> str:
    """Who may tell whether the pid in a temporary folder's name is alive: this host's name
    and, on Linux, the inode of this process's pid namespace (``_ns<inode>``). Containers that
    share a folder and a host name but not their pids (each has its own pid namespace) then
    never take each other's live run for a dead one of their own."""
    import re
    import socket

    host = re.sub(r"[^A-Za-z0-9_]", "_", socket.gethostname().split(".")[0]) or "host"
    try:
        return f"{host}_ns{os.stat('/proc/self/ns/pid').st_ino}"
    except OSError:  # no /proc (macOS, Windows): the host's pids are one namespace
        return host


def _alive(pid: int) -> bool:
    """Whether process ``pid`` exists on this host (POSIX)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True  # another user's process (or a number no pid can be): keep its folder
    return True
