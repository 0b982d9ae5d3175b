"""The decorator of tddp's compiled kernels: numba, cached on disk where that is possible."""

from __future__ import annotations

import warnings

import numba

_uncached: list[str] = []  # kernels compiled without a cache, for the one warning


def compiled(function):
    """``numba.njit(nogil=True)`` with an on-disk cache of the machine code.

    numba keeps the cache beside the source, or in the user's cache directory where the
    source's is read-only. Where neither can be written, the kernel is compiled in every
    process instead (a few seconds), with one warning that says how to keep it.
    """
    try:
        return numba.njit(cache=True, nogil=True)(function)
    except RuntimeError as error:  # numba: "cannot cache function ...: no locator available"
        if not _uncached:
            warnings.warn(
                f"tddp: {error}; compiled kernels are built anew in every process (a few "
                "seconds); set NUMBA_CACHE_DIR to a writable directory to keep them",
                stacklevel=2,
            )
        _uncached.append(function.__qualname__)
        return numba.njit(nogil=True)(function)
