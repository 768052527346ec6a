"""Numba's compiled symbols for functions of records, named by the record's layout.

Numba names a compiled function by its argument types, and a record type
(:class:`numba.core.types.Record`) by a counter of the process that made the type
(``Type._code``), not by its fields. Compiled code cached on disk keeps those names, so two
cached functions of *different* records, compiled in different processes, can carry the same
name; loaded into one process, the first loaded serves both. ftcontrol's blocks take records
whose fields are sized by the arm's joints: a run of the 4-joint plain arm after one of the
UR5e in one process then ran the UR5e's compiled detector on the plain arm's records — a
non-finite torque at step 0, then glibc's "corrupted size vs. prev_size" (a crash that
pooled campaign workers met once in a few trials). :func:`name_records_by_layout` makes the
name a hash of the record's full description (fields, types, offsets, size, alignment): the
same in every process, and different for different layouts.
"""

from __future__ import annotations

import hashlib

from numba.core.types import npytypes

_PATCHED = False


def _layout_code(self: npytypes.Record) -> tuple[str, tuple[int]]:
    """``Record.mangling_args`` by layout: (class name, (60-bit hash of ``self.name``,))."""
    digest = hashlib.sha1(self.name.encode()).hexdigest()[:15]
    return self.__class__.__name__, (int(digest, 16),)


def name_records_by_layout() -> None:
    """Replace ``Record.mangling_args`` (idempotent). Must run before anything compiles:
    ftcontrol's ``__init__`` calls it, and the code fingerprint that names the cache
    (:mod:`ftcontrol._cache`) covers this file, so no code named the old way is loaded."""
    global _PATCHED
    if not _PATCHED:
        npytypes.Record.mangling_args = property(_layout_code)  # type: ignore[assignment]
        _PATCHED = True
