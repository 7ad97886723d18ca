"""Files that are never seen half-written, and input files that are read with bounds
(see "reading input files" below)."""

from __future__ import annotations

import contextlib
import errno
import json
import os
import stat
import tempfile
import zipfile
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO

import yaml


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8, newlines as given) to ``path`` as :func:`atomic_write_bytes` does."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path`` (its folder created if need be),
    then rename it over ``path``: a reader sees the old file or the new one, never a torn one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(handle, "wb") as file:
            file.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)  # mkstemp makes it 0600
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def save_figure(figure: Any, path: Path) -> Path:
    """Lay out a matplotlib ``figure``, write it to ``path`` at 120 dpi through a temporary
    file beside it (a reader never sees half a picture) and close it; returns ``path``."""
    import matplotlib.pyplot as plt

    figure.tight_layout()
    temporary = path.with_name(f".{path.stem}.tmp.png")
    figure.savefig(temporary, dpi=120)
    plt.close(figure)
    temporary.replace(path)
    return path


# ---------------------------------------------------------------- reading input files
# Every file a command reads (a model zip, a checkpoint's parts, a config YAML, a sweep
# spec, the CSV and JSON files the figures and the sweep read back) is opened here: it must
# be a regular file once links are followed (a symbolic-link loop, a named pipe, a device
# or a folder is refused before anything reads it, so nothing hangs on a pipe or streams
# /dev/zero), no larger than the cap of its kind, and a zip's entries are checked against
# their caps from the central directory, before any is inflated, and again while they are
# read.  Each refusal is one ``InputFileError`` (a ``ValueError``: the command line turns
# it into one line, exit 2) naming the file and what is wrong with it; a missing file is a
# ``FileNotFoundError`` ("<what> not found: <path>").

MiB = 1 << 20
GiB = 1 << 30

LIMITS = {
    "config": 1 * MiB,  # a TrainConfig YAML: ~2 kB
    "spec": 1 * MiB,  # a sweep spec YAML
    "json": 64 * MiB,  # sweep.json, evaluation summaries, state.json, best.json
    "csv": 1 * GiB,  # metrics.csv (~250 bytes an episode), results.csv, validation.csv
    "npz": 256 * MiB,  # rng.npz (~10 kB), trajectories (~50 kB each)
    "model": 4 * GiB,  # a model zip: its entries are capped by the model they must fit
    "replay": 64 * GiB,  # a replay buffer: its entries are capped by the buffer they fill
    "xml": 16 * MiB,  # a drone MJCF
}
"""The largest file of each kind that is read (bytes)."""

MAX_ZIP_ENTRIES = 64
"""uavfire's zips hold at most a dozen entries (a model: 8, a replay buffer: 8)."""


class InputFileError(ValueError):
    """An input file that is refused: not a regular file, too large, torn or malformed."""


def _size(count: int) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if count >= scale:
            return f"{count / scale:.1f} {unit}"
    return f"{count} bytes"


def _kind_of(mode: int) -> str:
    for test, name in (
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISFIFO, "a named pipe"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def _limit(kind: str | int) -> int:
    return LIMITS[kind] if isinstance(kind, str) else int(kind)


def check_input_file(path: str | os.PathLike[str], what: str, *, limit: str | int) -> Path:
    """``path`` if it is a regular file (links followed) of at most ``limit`` bytes (a
    :data:`LIMITS` kind or a number); else ``FileNotFoundError`` or :class:`InputFileError`.
    Nothing is opened."""
    path = Path(path)
    shown = f"{what} {str(path)!r}"
    try:
        info = os.stat(path)
    except (FileNotFoundError, NotADirectoryError):
        if os.path.islink(path):
            raise InputFileError(f"{shown} is a symbolic link to nothing") from None
        raise FileNotFoundError(f"{what} not found: {path}") from None
    except OSError as error:
        if error.errno == errno.ELOOP:
            raise InputFileError(f"{shown} is a symbolic link loop") from None
        raise InputFileError(f"{shown}: cannot read it: {error.strerror or error}") from None
    except ValueError as error:  # an embedded NUL byte
        raise InputFileError(f"{shown} is not a usable path: {error}") from None
    _check_stat(info, shown, _limit(limit))
    return path


def _check_stat(info: os.stat_result, shown: str, limit: int) -> None:
    if not stat.S_ISREG(info.st_mode):
        raise InputFileError(f"{shown} is {_kind_of(info.st_mode)}, not a regular file")
    if info.st_size > limit:
        raise InputFileError(
            f"{shown} is {_size(info.st_size)}, larger than such a file may be ({_size(limit)})"
        )


def open_input(path: str | os.PathLike[str], what: str, *, limit: str | int) -> BinaryIO:
    """``path`` opened for reading, in binary, after :func:`check_input_file`.  It is opened
    without blocking and checked again through its descriptor, so a file swapped for a pipe
    in between is refused too."""
    path = check_input_file(path, what, limit=limit)
    shown = f"{what} {str(path)!r}"
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        handle = os.open(path, flags)
    except OSError as error:
        raise InputFileError(f"{shown}: cannot open it: {error.strerror or error}") from None
    try:
        _check_stat(os.fstat(handle), shown, _limit(limit))
    except BaseException:
        os.close(handle)
        raise
    return os.fdopen(handle, "rb")


def read_input_bytes(path: str | os.PathLike[str], what: str, *, limit: str | int) -> bytes:
    """The bytes of an input file (:func:`open_input`), never more than ``limit``."""
    cap = _limit(limit)
    with open_input(path, what, limit=cap) as handle:
        try:
            data = handle.read(cap + 1)
        except OSError as error:
            raise InputFileError(f"{what} {str(path)!r}: cannot read it: {error.strerror or error}") from None
    if len(data) > cap:
        raise InputFileError(f"{what} {str(path)!r} grew beyond {_size(cap)} while it was read")
    return data


def read_input_text(path: str | os.PathLike[str], what: str, *, limit: str | int) -> str:
    """An input file's text (UTF-8; :class:`InputFileError` when it is not)."""
    try:
        return read_input_bytes(path, what, limit=limit).decode("utf-8")
    except UnicodeDecodeError:
        raise InputFileError(f"{what} {str(path)!r} is not UTF-8 text") from None


def read_json(path: str | os.PathLike[str], what: str, *, limit: str | int = "json") -> Any:
    """The data of a JSON input file; a torn or malformed one is :class:`InputFileError`
    naming the file and the line."""
    text = read_input_text(path, what, limit=limit)
    try:
        return json.loads(text)
    except json.JSONDecodeError as error:
        raise InputFileError(
            f"{what} {str(path)!r} is not valid JSON (line {error.lineno}: {error.msg}); torn or damaged?"
        ) from None
    except RecursionError:
        raise InputFileError(f"{what} {str(path)!r} is nested too deeply") from None


# ---------------------------------------------------------------- YAML
class DuplicateKeyError(yaml.YAMLError):
    """A mapping that names one key twice (YAML itself would keep the last silently)."""

    def __init__(self, key: Any, line: int, first: int) -> None:
        super().__init__(f"key {key!r} appears twice in one mapping (line {line}, first on line {first})")
        self.key, self.line, self.first = key, line, first


class UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a duplicated key in any mapping, at any depth
    (merge keys ``<<`` may still be overridden, as YAML means them to be)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:  # unhashable: the constructor below says so
                    continue
                line = key_node.start_mark.line + 1
                if first is not None:
                    raise DuplicateKeyError(key, line, first)
                seen[key] = line
        return super().construct_mapping(node, deep)


def load_yaml_text(text: str) -> Any:
    """``yaml.safe_load`` with duplicate keys refused (:class:`DuplicateKeyError`)."""
    return yaml.load(text, Loader=UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass


def read_yaml_file(path: str | os.PathLike[str], what: str, *, limit: str | int = "config") -> Any:
    """The data of a YAML input file (:func:`open_input`'s checks); not UTF-8, not YAML,
    nested too deeply or with a duplicated key: :class:`InputFileError` naming the file
    (and the line)."""
    try:
        text = read_input_bytes(path, what, limit=limit).decode("utf-8")
    except UnicodeDecodeError:
        raise InputFileError(f"{path}: not a text file (YAML must be UTF-8)") from None
    try:
        return load_yaml_text(text)
    except RecursionError:
        raise InputFileError(f"{path}: nested too deeply to be a config") from None
    except DuplicateKeyError as error:
        raise InputFileError(f"{path}: {error}; keep one of them") from None
    except yaml.YAMLError as error:
        where = getattr(error, "problem_mark", None)
        line = f" (line {where.line + 1})" if where is not None else ""
        raise InputFileError(f"{path}: not valid YAML{line}") from None


# ---------------------------------------------------------------- zips and .npz
ZIP_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, OSError, NotImplementedError, RuntimeError)
"""What reading a damaged, truncated, encrypted or oddly compressed zip entry raises."""


@contextlib.contextmanager
def open_zip(
    path: str | os.PathLike[str],
    what: str,
    *,
    limit: str | int,
    entry_limit: int,
    entry_limits: dict[str, int] | None = None,
) -> Iterator[zipfile.ZipFile]:
    """A zip input file whose every entry declares at most its cap (``entry_limits[name]``,
    else ``entry_limit``) before any is inflated; read its entries with
    :func:`read_zip_entry`, which holds them to the cap again while inflating."""
    shown = f"{what} {str(path)!r}"
    with open_input(path, what, limit=limit) as handle:
        try:
            archive = zipfile.ZipFile(handle)
        except (*ZIP_ERRORS, ValueError) as error:
            raise InputFileError(
                f"cannot read {shown}: not a zip file (truncated or damaged?): {error}"
            ) from None
        with archive:
            entries = archive.infolist()
            if len(entries) > MAX_ZIP_ENTRIES:
                raise InputFileError(f"{shown} holds {len(entries)} entries, more than {MAX_ZIP_ENTRIES}")
            for info in entries:
                cap = (entry_limits or {}).get(info.filename, entry_limit)
                if info.file_size > cap:
                    raise InputFileError(
                        f"{shown}: entry {info.filename[:60]!r} inflates to {_size(info.file_size)}, "
                        f"more than it may ({_size(cap)}); not read"
                    )
            yield archive


def read_zip_entry(archive: zipfile.ZipFile, name: str, shown: str, *, limit: int) -> bytes:
    """Entry ``name`` of ``archive`` inflated, never beyond ``limit`` bytes whatever its
    header says; ``KeyError`` when it is absent, :class:`InputFileError` when it is damaged
    or too large.  ``shown`` names the file in messages."""
    info = archive.getinfo(name)
    if info.file_size > limit:
        raise InputFileError(
            f"{shown}: entry {name!r} inflates to {_size(info.file_size)}, more than {_size(limit)}"
        )
    try:
        with archive.open(info) as entry:
            data = entry.read(limit + 1)
    except ZIP_ERRORS as error:
        raise InputFileError(f"{shown}: entry {name!r} is damaged: {error}") from None
    if len(data) > limit:
        raise InputFileError(f"{shown}: entry {name!r} inflates beyond {_size(limit)}")
    return data


@contextlib.contextmanager
def open_npz(
    path: str | os.PathLike[str],
    what: str,
    *,
    limit: str | int,
    entry_limit: int,
    entry_limits: dict[str, int] | None = None,
) -> Iterator[Any]:
    """``numpy.load`` of an ``.npz`` input file (no pickles), after :func:`open_zip`'s checks
    of its entries (``entry_limits`` keys are array names, without ``.npy``).  Arrays load
    lazily, as numpy's own; a damaged one raises from ``ZIP_ERRORS`` or ``ValueError`` when
    it is read, for the caller to report."""
    import numpy as np

    caps = {f"{name}.npy": cap for name, cap in (entry_limits or {}).items()}
    with open_zip(path, what, limit=limit, entry_limit=entry_limit, entry_limits=caps) as archive:
        handle = archive.fp
        handle.seek(0)
        try:
            arrays = np.load(handle, allow_pickle=False)
        except (*ZIP_ERRORS, ValueError) as error:
            raise InputFileError(f"{what} {str(path)!r} is not an .npz file: {error}") from None
        with arrays:
            yield arrays
