"""Where the package keeps what it can rebuild: the simulated map and numba's compiled kernels.

numba checks a cached kernel against its own file's timestamp only, so a kernel that calls into
another module would keep running a stale copy after that module changes. Keying numba's cache folder
on a hash of every private kernel module (``_*.py``) makes any kernel change start a fresh cache.
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
import sys
import tempfile
import warnings
from pathlib import Path

#: Why compiled kernels will not be kept where they should (configure_numba_cache), said by
#: announce_compilation as a warning; None when the cache is fine.
cache_problem: str | None = None


def cache_root() -> Path:
    """$RGBD_MCL_CACHE, else ~/.cache/rgbd-mcl."""
    env = os.environ.get("RGBD_MCL_CACHE")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "rgbd-mcl"


@functools.cache
def kernel_source_hash() -> str:
    """A hash of every private kernel module (a ``_*.py`` that imports numba), read once a process
    (start-up and each prange runner). The other private modules (limits, files, validation) compile
    nothing: a change there keeps the cache, which the first run after it would spend a minute refilling."""
    digest = hashlib.sha1()
    package = Path(__file__).parent
    for path in sorted(package.rglob("_*.py")):
        source = path.read_bytes()
        if _KERNEL_MARK.search(source) is None:
            continue
        digest.update(path.relative_to(package).as_posix().encode())
        digest.update(source)
    return digest.hexdigest()[:16]


#: What a kernel module has: an import of numba, at the start of a line.
_KERNEL_MARK = re.compile(rb"^(import numba|from numba)\b", re.MULTILINE)


def _writable(folder: str) -> bool:
    """Whether files can be created in ``folder`` (made if missing); a real probe, since os.access says
    yes to root on a read-only mount."""
    try:
        os.makedirs(folder, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False


def configure_numba_cache() -> None:
    """Point numba's cache at cache_root()/numba/<hash> (a temporary folder when that cannot be
    written), unless the user chose NUMBA_CACHE_DIR.

    Before numba is imported the environment variable says it (numba reads it on import), so importing
    the package does not load numba; after, numba's config is set directly."""
    global cache_problem
    chosen = os.environ.get("NUMBA_CACHE_DIR")
    if chosen:
        if not _writable(chosen):
            cache_problem = (f"NUMBA_CACHE_DIR {chosen} cannot be written: the kernels compile again on every "
                             f"run (about a minute); point it at a writable folder")
        return
    digest = kernel_source_hash()
    folder = str(cache_root() / "numba" / digest)
    if not _writable(folder):
        # numba would otherwise fall back to __pycache__ beside the installed sources
        wanted = folder
        folder = os.path.join(tempfile.gettempdir(), f"rgbd-mcl-numba-{os.getuid() if hasattr(os, 'getuid') else 0}",
                              digest)
        cache_problem = (f"{wanted} cannot be written: compiled kernels are kept in {folder} instead"
                         if _writable(folder) else
                         f"neither {wanted} nor {folder} can be written: the kernels compile again on every run "
                         f"(about a minute)") + "; set RGBD_MCL_CACHE to a writable folder"
    numba = sys.modules.get("numba")
    if numba is None:
        os.environ["NUMBA_CACHE_DIR"] = folder
    else:
        numba.config.CACHE_DIR = folder


def kernels_compiled() -> bool:
    """Whether numba's cache folder holds compiled kernels already (cheap: a directory listing), so a
    command can say "compiling kernels" before a first run's silent half-minute."""
    folder = os.environ.get("NUMBA_CACHE_DIR")
    numba = sys.modules.get("numba")
    if numba is not None:
        folder = numba.config.CACHE_DIR or folder
    if not folder or not Path(folder).is_dir():
        return False
    return any(Path(folder).rglob("*.nbi"))


def jit_disabled() -> bool:
    """Whether NUMBA_DISABLE_JIT is on (numba's debugging switch, an integer): every kernel then runs as
    Python (the quick sim export's localize, 7 s at 20 particles compiled, ran past 5 minutes)."""
    value = os.environ.get("NUMBA_DISABLE_JIT", "").strip()
    return value not in ("", "0")


def announce_compilation(command: str) -> bool:
    """Print a line before the first compile of a cold cache (and return True: the run's timings include
    it); warn when the cache cannot be written."""
    if cache_problem is not None:
        warnings.warn(cache_problem, stacklevel=2)
    if kernels_compiled():
        return False
    print(f"{command}: compiling kernels (first run only, about half a minute)", flush=True)
    return True
