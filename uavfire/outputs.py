"""Checks that an output path can be written, made before any work and leaving nothing
behind: a run folder (``uavfire train --out``), a video or a results file.  A bad path is
one ``ValueError`` naming it and the reason, instead of a traceback (or ffmpeg's broken
pipe) once the work is done.

Permissions are tested by creating and removing a temporary file, not with ``os.access``
(which answers yes to root even where the file system refuses).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def _nearest_existing(path: Path) -> Path:
    """``path`` or its closest ancestor that exists."""
    for candidate in (path, *path.parents):
        if candidate.exists():
            return candidate
    return Path(".")


def _probe(folder: Path, shown: str) -> None:
    """Raise ``ValueError`` unless a file can be created (and is removed) in ``folder``."""
    if not folder.is_dir():
        raise ValueError(f"{shown}: {str(folder)!r} is not a folder")
    try:
        handle, probe = tempfile.mkstemp(prefix=".uavfire-probe-", dir=folder)
        os.close(handle)
        os.unlink(probe)
    except OSError as error:
        raise ValueError(f"{shown}: cannot write in {str(folder)!r}: {error.strerror or error}") from None


def check_output_dir(path: str | os.PathLike[str], what: str = "output folder") -> Path:
    """A folder that exists and is writable, or that can be created (every existing part
    of the path a folder, the deepest one writable).  Nothing is created."""
    path = Path(path)
    shown = f"{what} {str(path)!r}"
    if path.exists() and not path.is_dir():
        raise ValueError(f"{shown} is a file, not a folder")
    _probe(_nearest_existing(path), shown)
    return path


def check_output_file(path: str | os.PathLike[str], what: str = "output file") -> Path:
    """A file that can be written: not a folder, writable when it exists, and its folder
    writable or creatable.  Nothing is created."""
    path = Path(path)
    shown = f"{what} {str(path)!r}"
    if path.is_dir():
        raise ValueError(f"{shown} is a folder, not a file")
    if path.exists():
        try:
            with open(path, "ab"):
                pass
        except OSError as error:
            raise ValueError(f"{shown}: cannot write it: {error.strerror or error}") from None
    _probe(_nearest_existing(path.parent), shown)  # files are replaced through a temporary beside them
    return path


def make_parent(path: str | os.PathLike[str]) -> Path:
    """Create the folders above ``path`` (``ValueError`` when a part of it is a file or
    the file system refuses)."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ValueError(f"cannot create {str(path.parent)!r}: {error.strerror or error}") from None
    return path


def out_folder_argument(text: str) -> Path:
    """The argparse ``type`` of a ``--out`` folder that a command fills (a run, a sweep):
    neither empty nor the current folder, which would scatter the command's files among
    the user's."""
    import argparse

    if not text.strip():
        raise argparse.ArgumentTypeError("is empty: it would write into the current folder; name a folder")
    if Path(text) == Path("."):
        raise argparse.ArgumentTypeError(
            f"{text!r} is the current folder; name a folder of its own, such as runs/NAME"
        )
    return Path(text)


IGNORED_ENTRIES = frozenset({".lock"})
"""Entries a command's failed start may leave in a folder that existed before it."""


def check_fresh_folder(
    path: str | os.PathLike[str], what: str, *, markers: tuple[str, ...], command: str
) -> None:
    """Refuse (``ValueError``) an existing folder that holds files but none of ``markers``
    (what a folder of ``command`` always holds): a user's folder, which a run would mix its
    files into.  A missing or empty folder passes.  Nothing is written."""
    path = Path(path)
    if not path.is_dir() or any(os.path.lexists(path / marker) for marker in markers):
        return
    try:
        entries = sorted(entry.name for entry in path.iterdir() if entry.name not in IGNORED_ENTRIES)
    except OSError as error:
        raise ValueError(f"{what} {str(path)!r}: cannot list it: {error.strerror or error}") from None
    if entries:
        listed = ", ".join(repr(name) for name in entries[:3]) + (", ..." if len(entries) > 3 else "")
        raise ValueError(
            f"{what} {str(path)!r} holds other files ({listed}) and is not a folder of {command}: "
            "name a new or empty folder"
        )
