"""Keep numba's on-disk cache of this subpackage consistent with its sources.

numba invalidates a cached function when *its own* file changes, but not when a function it calls
from another file does: ``polymass.polygon_mass`` compiled against an older ``owens_t`` keeps the
old code. Before the kernels are imported, :func:`refresh` compares a hash of every source file
of ``riskplan.risk`` (and the numba version) with the one recorded beside the cache and, if they
differ, deletes this subpackage's cache entries so everything recompiles together. Best effort: a
read-only install (numba then caches elsewhere) or a race with another process is harmless.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

STAMP = "riskplan_risk_sources.sha256"


def sources_digest(package_dir: Path) -> str:
    """sha256 over the subpackage's ``*.py`` files (sorted by name) and the numba version."""
    import numba

    h = hashlib.sha256(numba.__version__.encode())
    for f in sorted(package_dir.glob("*.py")):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def refresh(package_dir: Path | None = None) -> bool:
    """Delete stale numba cache entries of the subpackage; True if entries were removed."""
    package_dir = Path(package_dir or Path(__file__).resolve().parent)
    cache = package_dir / "__pycache__"
    stamp = cache / STAMP
    try:
        digest = sources_digest(package_dir)
        if stamp.is_file() and stamp.read_text().strip() == digest:
            return False
        removed = False
        if cache.is_dir():
            for f in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
                f.unlink(missing_ok=True)
                removed = True
        cache.mkdir(exist_ok=True)
        tmp = cache / f".{STAMP}.{os.getpid()}"
        tmp.write_text(digest)
        tmp.replace(stamp)
        return removed
    except OSError:
        return False
