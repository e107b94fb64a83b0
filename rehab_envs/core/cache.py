"""Where compiled kernels are cached, keyed by the package's own sources.

Numba invalidates a function's disk cache only when *its own* file changes, so editing a
helper in another module (``linalg.py``, a patient condition module, a layout) would leave
every caller's cached machine code stale. :func:`configure_numba_cache` therefore points
numba's cache at ``<root>/numba/<digest>``, where the digest hashes every ``.py`` file of
the package (and numba's version): any source edit starts a fresh cache, and caches of
older sources are removed once unused for an hour. ``rehab_envs/__init__.py`` calls it before any kernel is
decorated. Set ``NUMBA_CACHE_DIR`` yourself to opt out.
"""
from __future__ import annotations

import functools
import hashlib
import os
import shutil
import time
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1]


def cache_root() -> Path:
    """``$REHAB_ENVS_CACHE_DIR`` or ``~/.cache/rehab_envs``."""
    d = os.environ.get("REHAB_ENVS_CACHE_DIR")
    return Path(d) if d else Path.home() / ".cache" / "rehab_envs"


def hash_files(files, extra: bytes = b"") -> str:
    h = hashlib.sha256(extra)
    for f in sorted(set(Path(f) for f in files)):
        h.update(str(f.name).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:20]


@functools.lru_cache(maxsize=1)
def source_digest() -> str:
    """Digest of the package's ``.py`` sources and numba's version."""
    import numba
    return hash_files(PACKAGE.rglob("*.py"), numba.__version__.encode())


def configure_numba_cache() -> Path | None:
    """Point numba's disk cache at a directory keyed by :func:`source_digest`."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    import numba
    base = cache_root() / "numba"
    target = base / source_digest()
    try:
        target.mkdir(parents=True, exist_ok=True)
        now = time.time()
        for old in base.iterdir():
            # another process may still be using a cache of other sources: only drop
            # directories unused for an hour
            if old.is_dir() and old.name != target.name and now - old.stat().st_mtime > 3600:
                shutil.rmtree(old, ignore_errors=True)
    except OSError:
        return None  # read-only home: numba falls back to its default locations
    numba.config.CACHE_DIR = str(target)
    return target
