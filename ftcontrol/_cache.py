"""The code's fingerprint, and where Numba keeps its compiled cache.

Numba's on-disk cache checks only the file of the function it caches: a cached function that
calls a function of another module keeps the old compiled call after that module changes
(the supervisor, say, after a change to the reference). :func:`configure_numba_cache`
therefore points Numba at a directory named by a hash of every ftcontrol source file, so a
change anywhere compiles afresh; an ``NUMBA_CACHE_DIR`` set by the user is left alone. The
writers and the command line (:data:`NOT_COMPILED`) are left out of the hash: they hold no
compiled code and nothing compiled reads them, and a figure's edit should not recompile the
closed loop.
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
import shutil
import time
from pathlib import Path

_HERE = Path(__file__).resolve().parent
_NAME = re.compile(r"^numba-[0-9a-f]{16}$")
#: Sources (folders, files) that hold no compiled code and that no compiled code reads: the
#: writers over a result, the command line and the benchmark (it runs scenarios; nothing
#: compiled reads it). Left out of the fingerprint.
NOT_COMPILED = ("writers", "cli.py", "benchmark")
#: A cache of other code untouched this long is removed [s].
STALE_AFTER_S = 7 * 24 * 3600.0


@functools.cache
def code_fingerprint() -> str:
    """Hash of the ftcontrol sources (but :data:`NOT_COMPILED`) and the bundled models
    (16 hex digits)."""
    h = hashlib.sha1()
    files = sorted(_HERE.rglob("*.py")) + sorted((_HERE.parent / "models").rglob("*.xml"))
    left_out = [_HERE / folder for folder in NOT_COMPILED]
    for f in files:
        if "__pycache__" in f.parts or any(f.is_relative_to(d) for d in left_out):
            continue
        h.update(f.relative_to(_HERE.parent).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def cache_root() -> Path:
    """``$XDG_CACHE_HOME/ftcontrol`` (default ``~/.cache/ftcontrol``)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "ftcontrol"


def configure_numba_cache() -> Path | None:
    """Use ``cache_root()/numba-<fingerprint>`` as Numba's cache unless ``NUMBA_CACHE_DIR`` is
    set; remove the caches of other fingerprints untouched for a week (only directories named
    so: what ftcontrol made). Returns the directory used, or None when the user's setting
    stands or no cache directory can be made (Numba then caches beside the sources)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    root = cache_root()
    here = root / f"numba-{code_fingerprint()}"
    try:
        here.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    now = time.time()
    for old in root.iterdir():  # another checkout may still use a recent one: keep those
        if old == here or not _NAME.match(old.name):
            continue
        try:  # another process may be removing it at the same time
            stale = old.is_dir() and now - old.stat().st_mtime > STALE_AFTER_S
        except OSError:
            continue
        if stale:
            shutil.rmtree(old, ignore_errors=True)
    os.environ["NUMBA_CACHE_DIR"] = str(here)
    import numba.core.config

    numba.core.config.CACHE_DIR = str(here)  # numba read its environment when imported
    return here
