"""What ftcontrol wrote into an output folder, so that ``--overwrite`` deletes only that.

Every command that writes a folder (``run``, ``compare``, ``campaign``, ``benchmark``,
``analyze``) records each file it finished in :data:`MANIFEST` beside them: its path relative
to the folder and its SHA-256, or no hash for a file that grows while the command runs (a
campaign's row journal). ``--overwrite`` then removes a file only when the record lists it and
its content is still what ftcontrol wrote; a file the user wrote or changed is kept, and a
command that would write over one refuses before any work, naming it.
:func:`check_writable_dir` checks, before any work, that a folder can be made and written.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ftcontrol.errors import ConfigError

#: The record's file name, in the output folder.
MANIFEST = ".ftcontrol-written.json"
_FORMAT = 1


def check_writable_dir(out: Path, option: str = "--out") -> None:
    """Refuse, before anything runs, an output directory that cannot be made or written:
    a file there or above it, a name the system refuses, or a nearest existing folder where
    a file cannot be made (tried: a temporary file, removed at once; ``os.access`` says yes
    to root everywhere, ``/proc`` included)."""
    import tempfile

    try:
        if out.exists() and not out.is_dir():
            raise ConfigError(f"{option} {str(out)!r} exists and is not a directory")
        above = out.absolute()
        while not above.exists():
            above = above.parent
        if not above.is_dir():
            raise ConfigError(
                f"{option} {str(out)!r} is below {str(above)!r}, a file, not a folder"
            )
        with tempfile.TemporaryFile(dir=above):
            pass
    except OSError as exc:
        raise ConfigError(
            f"{option} {str(out)!r} cannot be written: {exc.strerror or exc}"
        ) from None


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _key(out: Path, path: Path | str) -> str:
    """``path`` relative to ``out``: an absolute path or one that starts with ``out`` is
    taken as it is, any other relative path as relative to ``out``."""
    p = Path(path)
    if not p.is_absolute() and p.parts[: len(out.parts)] != out.parts:
        p = out / p
    # lexically, not through symbolic links: a linked figures/ is still out/figures
    return Path(os.path.abspath(p)).relative_to(os.path.abspath(out)).as_posix()


def read(out: Path) -> dict[str, str | None]:
    """The files ``out``'s record lists: relative path → SHA-256 (``None``: not hashed).

    A missing, unreadable or malformed record lists nothing (then nothing there counts as
    ftcontrol's)."""
    try:
        data = json.loads((out / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    files = data.get("files") if isinstance(data, dict) else None
    if not isinstance(files, dict):
        return {}
    return {k: v for k, v in files.items() if v is None or isinstance(v, str)}


def record(out: Path, paths: Iterable[Path | str], *, hashed: bool = True) -> None:
    """Add ``paths`` (files in ``out``, absolute or relative to it) to ``out``'s record.

    With ``hashed`` the record keeps each file's SHA-256 (``--overwrite`` removes it only
    while unchanged); without, the name only (a file that still grows). The record is
    rewritten whole through a temporary file: a killed command leaves the old one or the new.
    """
    files = read(out)
    for path in paths:
        key = _key(out, path)
        files[key] = _digest(out / key) if hashed else None
    _write(out, files)


def _check_record(out: Path) -> None:
    if (out / MANIFEST).is_dir():  # os.replace could not put the record there
        raise ConfigError(
            f"{str(out / MANIFEST)!r} is a folder; ftcontrol keeps its record of the files it "
            "wrote there as a file: move it away, or choose another directory"
        )


def _write(out: Path, files: dict[str, str | None]) -> None:
    _check_record(out)
    part = out / (MANIFEST + ".part")
    part.write_text(
        json.dumps({"format": _FORMAT, "files": dict(sorted(files.items()))}, indent=1),
        encoding="utf-8",
    )
    os.replace(part, out / MANIFEST)


def forget(out: Path, names: Iterable[str]) -> None:
    """Drop ``names`` from the record (files ftcontrol itself removed)."""
    files = read(out)
    gone = [n for n in names if n in files]
    if not gone:
        return
    for n in gone:
        del files[n]
    _write(out, files)


def write_atomically(
    out: Path, path: Path, write: Callable[[Path], Any], hashed: bool = True
) -> Path:
    """``write(part)`` to ``<path>.part``, then rename it to ``path`` (in ``out``) and record
    it: a command killed meanwhile leaves the previous file or none, never a truncated one.

    Both names are recorded before anything is written, ``path`` without a hash until it is
    whole: a command killed (or interrupted) anywhere, between the rename and the record
    too, leaves whatever is there ftcontrol's, which ``--overwrite`` removes. A ``write`` that
    raises leaves the record as it was.

    Raises:
        ConfigError: ``<path>.part`` is there and is not ftcontrol's (a user's file).
    """
    part = path.with_name(path.name + ".part")
    key, final = _key(out, part), _key(out, path)
    files = read(out)
    if part.exists() and key not in files:
        raise ConfigError(
            f"{str(part)!r} is not ftcontrol's (not listed in {MANIFEST}), and ftcontrol writes "
            f"{path.name} through it: move it away, or choose another directory"
        )
    before = files.get(final, _ABSENT)
    _write(out, files | {key: None, final: None})
    try:
        write(part)
    except BaseException:
        part.unlink(missing_ok=True)
        files = read(out)
        files.pop(key, None)
        if before is _ABSENT:
            files.pop(final, None)
        else:
            files[final] = before
        _write(out, files)
        raise
    os.replace(part, path)
    files = read(out)
    files.pop(key, None)
    files[final] = _digest(path) if hashed else None
    _write(out, files)
    return path


#: No entry in the record (``None`` is an entry without a hash).
_ABSENT = object()


@dataclass(frozen=True)
class Survey:
    """``out``'s files sorted by whose they are (relative paths)."""

    ours: tuple[str, ...]
    """Listed in the record and unchanged (or not hashed): ``--overwrite`` removes these."""
    changed: tuple[str, ...]
    """Listed, but their content is no longer what ftcontrol wrote: kept."""
    foreign: tuple[str, ...]
    """Among the names asked about, there but not listed: kept."""


def survey(out: Path, names: Iterable[str] = ()) -> Survey:
    """Sort what ``out``'s record lists, and those of ``names`` that exist unlisted.

    ``names`` are the files the next command would write (relative to ``out``)."""
    files = read(out)
    ours, changed = [], []
    for key, digest in files.items():
        path = out / key
        if not path.is_file():
            continue
        if digest is None or _digest(path) == digest:
            ours.append(key)
        else:
            changed.append(key)
    foreign = [n for n in names if n not in files and (out / n).exists()]
    return Survey(tuple(sorted(ours)), tuple(sorted(changed)), tuple(sorted(set(foreign))))


def plan_clear(
    out: Path, writes: Iterable[str], removable: Iterable[str] = (), option: str = "--out"
) -> list[str]:
    """For ``--overwrite``: check that none of ``writes`` (what the next command writes,
    relative to ``out``) is someone else's file, and return those of ``writes`` and
    ``removable`` (the command's outputs in any variant: other formats, half-written
    ``.part`` files) that ftcontrol wrote and nobody changed since: what :func:`remove` then
    deletes. Nothing is removed here; a file of ftcontrol's that another command wrote there
    is not among them.

    Raises:
        ConfigError: One of ``writes`` exists and the record does not list it (a user's own
            file), or was changed since ftcontrol wrote it.
    """
    _check_record(out)
    writes = list(writes)
    writes += [f"{n}.part" for n in writes]  # written first, then renamed (write_atomically)
    wanted = {*writes, *removable, *(f"{n}.part" for n in removable)}
    s = survey(out, sorted(wanted))
    clash = sorted({*(n for n in s.foreign if n in writes), *(n for n in s.changed if n in writes)})
    if clash:
        shown = ", ".join(repr(str(out / n)) for n in clash[:5])
        more = f" and {len(clash) - 5} more" if len(clash) > 5 else ""
        one = len(clash) == 1
        raise ConfigError(
            f"{option}: {shown}{more} {'is' if one else 'are'} not ftcontrol's (not listed in "
            f"{MANIFEST}, or changed since ftcontrol wrote {'it' if one else 'them'}), and "
            "this command would write over "
            f"{'it' if one else 'them'}; --overwrite deletes only what ftcontrol wrote: move "
            f"{'it' if one else 'them'} away, or choose another directory"
        )
    return [name for name in s.ours if name in wanted]


def remove(out: Path, names: Iterable[str]) -> list[str]:
    """Delete ``names`` (relative to ``out``: what :func:`plan_clear` returned) and drop them
    from the record.

    Returns:
        The relative paths removed (those already gone are skipped).

    Raises:
        ConfigError: A file cannot be removed.
    """
    removed = []
    for name in names:
        path = out / name
        try:
            path.unlink()
        except FileNotFoundError:
            continue
        except OSError as exc:
            raise ConfigError(f"--overwrite: cannot remove {str(path)!r}: {exc.strerror}") from None
        removed.append(name)
    forget(out, removed)
    return removed


def clear(
    out: Path, writes: Iterable[str], removable: Iterable[str] = (), option: str = "--out"
) -> list[str]:
    """:func:`plan_clear`, then :func:`remove`: nothing is removed when a check fails.

    Returns:
        The relative paths removed.
    """
    return remove(out, plan_clear(out, writes, removable, option))
