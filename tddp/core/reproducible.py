"""The reproducible mode: the same seed gives the same numbers on every x86-64-v3 machine.

Three libraries pick their arithmetic by the CPU they run on, and one rounding difference
grows through a chaotic simulation (the pouring task) into a different run:

* numpy's OpenBLAS (``DYNAMIC_ARCH``) picks its kernels by CPU at load time, and splits
  large products over threads;
* numpy's own loops (``exp``, sums) dispatch to AVX2 or AVX-512 variants at load time;
* numba compiles the LWR kernels for the host CPU (AVX-512 where there is one);
* JAX (the ``nn`` model) compiles with XLA for the host's widest instruction set.

The mode pins all of them to the x86-64-v3 level (Haswell, 2013: AVX2 and FMA; every
x86-64 server and desktop CPU of the last ten years runs it) and to one thread, through
environment variables that each library reads once, when it loads (`ENVIRONMENT`). It
must therefore be set before numpy is imported: the ``tddp`` command does so by starting
itself again with them (`reexec`) for the commands that run episodes; a process started
with them passes them on to its experiment workers. In Python (``tddp.learn``) numpy is
already loaded, so the mode cannot be applied there; `status` says whether the process
runs pinned, and every experiment's result.json records it (`describe`).
"""

from __future__ import annotations

import ctypes
import os
import platform
import sys
from importlib import metadata
from typing import Any

LEVEL = "x86-64-v3"
"""The instruction-set level the mode pins every library to (the psABI's name)."""

SWITCH = "TDDP_REPRODUCIBLE"
"""Environment variable: ``0`` turns the mode off for the ``tddp`` command (default on)."""

ENVIRONMENT = {
    "OPENBLAS_CORETYPE": "Haswell",  # OpenBLAS's x86-64-v3 kernels, whatever the CPU
    "OPENBLAS_NUM_THREADS": "1",  # one thread: no split of a product's sums
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",  # a numpy built on MKL instead of OpenBLAS
    "MKL_CBWR": "AVX2,STRICT",
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",  # numpy's AVX-512 loops
    "NUMBA_CPU_NAME": LEVEL,  # numba's target, and its cache key
    "NUMBA_CPU_FEATURES": "",  # the level's own features, not the host's
    "NUMBA_DISABLE_INTEL_SVML": "1",  # SVML's math where icc_rt is installed
}
"""The variables the mode sets (besides ``XLA_FLAGS``, which it extends: `XLA`)."""

XLA = ("--xla_cpu_max_isa=AVX2", "--xla_cpu_multi_thread_eigen=false")
"""The XLA flags the mode adds to ``XLA_FLAGS``: JAX compiles for AVX2, one thread."""

REQUIRED_FLAGS = ("avx", "avx2", "fma", "bmi1", "bmi2", "f16c", "movbe", "abm")
"""/proc/cpuinfo flags of x86-64-v3 (``abm`` is lzcnt); without them the mode is off."""


def pinned_environment(environ: dict[str, str] | None = None) -> dict[str, str]:
    """``environ`` (default ``os.environ``) with the mode's variables set."""
    env = dict(os.environ if environ is None else environ)
    env.update(ENVIRONMENT)
    flags = env.get("XLA_FLAGS", "").split()
    names = {flag.split("=", 1)[0] for flag in flags}
    env["XLA_FLAGS"] = " ".join(flags + [f for f in XLA if f.split("=", 1)[0] not in names])
    return env


def is_pinned(environ: dict[str, str] | None = None) -> bool:
    """Whether ``environ`` (default ``os.environ``) holds every variable of the mode."""
    env = os.environ if environ is None else environ
    if any(env.get(name) != value for name, value in ENVIRONMENT.items()):
        return False
    flags = env.get("XLA_FLAGS", "").split()
    return all(flag in flags for flag in XLA)


def wanted(environ: dict[str, str] | None = None) -> bool:
    """Whether the ``tddp`` command should apply the mode (``TDDP_REPRODUCIBLE`` not 0)."""
    env = os.environ if environ is None else environ
    return env.get(SWITCH, "1").strip().lower() not in ("0", "off", "false", "no")


def supported() -> str | None:
    """None where the mode can run here, else why not (not x86-64, or below x86-64-v3)."""
    machine = platform.machine().lower()
    if machine not in ("x86_64", "amd64"):
        return f"the mode pins x86-64 kernels and this machine is {machine}"
    flags = _cpuinfo().get("flags", "").split()
    if flags and not all(f in flags for f in REQUIRED_FLAGS):
        missing = [f for f in REQUIRED_FLAGS if f not in flags]
        return f"this CPU lacks {', '.join(missing)} of {LEVEL}"
    return None


def reexec(argv: list[str]) -> None:
    """Start this command again with the mode's environment, if it wants the mode and lacks it.

    Returns (and runs unpinned) where the mode is off (``TDDP_REPRODUCIBLE=0``), already
    applied, or not supported here (with one note on stderr saying why).
    """
    if not wanted() or is_pinned():
        return
    reason = supported()
    if reason:
        print(f"tddp: reproducible mode off: {reason}", file=sys.stderr, flush=True)
        return
    sys.stdout.flush()
    sys.stderr.flush()
    os.execve(sys.executable, [sys.executable, "-m", "tddp.cli", *argv], pinned_environment())


def status() -> str:
    """``on`` (this process started pinned), ``off`` or ``partly`` (some variables set)."""
    if is_pinned():
        return "on"
    return "partly" if any(name in os.environ for name in ENVIRONMENT) else "off"


def describe() -> dict[str, Any]:
    """The platform of this process, for result.json: CPU, BLAS, targets, versions, mode."""
    info = _cpuinfo()
    return {
        "reproducible_mode": status(),
        "level": LEVEL if status() == "on" else None,
        "machine": platform.machine(),
        "cpu": info.get("model name") or platform.processor() or None,
        "system": f"{platform.system()} {platform.release()}",
        "libc": " ".join(platform.libc_ver()).strip() or None,
        "python": platform.python_version(),
        "blas": blas(),
        "numba_target": _numba_target(),
        "xla_flags": os.environ.get("XLA_FLAGS") or None,
        "versions": {
            name: _version(name) for name in ("numpy", "scipy", "numba", "llvmlite", "jax")
        },
    }


def blas() -> dict[str, Any]:
    """numpy's BLAS: library and version, and the core type OpenBLAS runs (if loaded)."""
    result: dict[str, Any] = {"library": None, "version": None, "coretype": None}
    if "numpy" not in sys.modules:
        return result
    try:
        import numpy

        deps = numpy.show_config(mode="dicts")["Build Dependencies"]["blas"]
        result["library"], result["version"] = deps.get("name"), deps.get("version")
    except Exception:  # another numpy's layout: leave it unknown rather than guess
        pass
    result["coretype"] = _openblas_corename()
    result["threads"] = os.environ.get("OPENBLAS_NUM_THREADS")
    return result


def _openblas_corename() -> str | None:
    """The core type of the OpenBLAS loaded in this process (from /proc/self/maps)."""
    try:
        with open("/proc/self/maps") as maps:
            paths = {line.split()[-1] for line in maps if "openblas" in line.lower()}
    except OSError:
        return None
    for path in sorted(paths):
        try:
            library = ctypes.CDLL(path)
        except OSError:
            continue
        for symbol in ("scipy_openblas_get_corename64_", "openblas_get_corename64_"):
            for name in (symbol, symbol.rstrip("_").replace("64", ""), "openblas_get_corename"):
                function = getattr(library, name, None)
                if function is not None:
                    function.restype = ctypes.c_char_p
                    return function().decode()
    return None


def _numba_target() -> dict[str, Any] | None:
    if "numba" not in sys.modules:
        return {"cpu": os.environ.get("NUMBA_CPU_NAME") or "host", "features": None}
    import numba

    name = numba.config.CPU_NAME
    if name is None:
        import llvmlite.binding as ll

        name = f"host ({ll.get_host_cpu_name()})"
    return {"cpu": name, "features": numba.config.CPU_FEATURES}


def _cpuinfo() -> dict[str, str]:
    info: dict[str, str] = {}
    try:
        with open("/proc/cpuinfo") as cpuinfo:
            for line in cpuinfo:
                key, _, value = line.partition(":")
                key = key.strip()
                if not line.strip():
                    break  # the first processor is enough
                info.setdefault(key, value.strip())
    except OSError:
        pass
    return info


def _version(distribution: str) -> str | None:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None
