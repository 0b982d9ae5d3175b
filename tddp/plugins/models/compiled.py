"""The decorator of tddp's compiled kernels: numba, cached on disk where that is possible."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numba

_uncached: list[str] = []  # kernels compiled without a cache, for the one warning
_kernels: list = []  # every cached kernel, to tell whether a first use will compile
_announced = False


def compiled(function):
    """``numba.njit(nogil=True)`` with an on-disk cache of the machine code.

    numba keeps the cache beside the source, or in the user's cache directory where the
    source's is read-only. Where neither can be written, the kernel is compiled in every
    process instead (a few seconds), with one warning that says how to keep it.
    """
    try:
        kernel = numba.njit(cache=True, nogil=True)(function)
        _kernels.append(kernel)
        return kernel
    except RuntimeError as error:  # numba: "cannot cache function ...: no locator available"
        if not _uncached:
            warnings.warn(
                f"tddp: {error}; compiled kernels are built anew in every process (a few "
                "seconds); set NUMBA_CACHE_DIR to a writable directory to keep them",
                stacklevel=2,
            )
        _uncached.append(function.__qualname__)
        return numba.njit(nogil=True)(function)


def announce_compilation(what: str) -> None:
    """Say on stderr, once per process, that first use will compile kernels (a pause).

    numba compiles on a kernel's first call; without machine code in its cache (the
    first run after installing or changing tddp) that takes 10–30 s, which would
    otherwise look like a hang (bench/lwr_compile.py: 17–21 s of CPU time on a 2-core x86-64
    machine, more wall time under load). ``what`` names the user of the kernels.
    """
    global _announced
    if _announced:
        return
    _announced = True
    # None cached: the first run after installing (or changing) tddp. A task that later
    # uses a kernel no earlier task used compiles only that one, without a note.
    if _uncached or not any(_cached(k) for k in _kernels):
        print(
            f"tddp: compiling the kernels of {what} on first use (10–30 s, "
            "once; later runs load them from numba's cache)",
            file=sys.stderr,
            flush=True,
        )


def _cached(kernel) -> bool:
    """Whether numba's cache holds an index for ``kernel`` (then it loads, not compiles)."""
    try:
        return Path(kernel._cache._cache_file._index_path).exists()
    except AttributeError:  # another numba's internals: say nothing rather than guess
        return True
