"""How chutefem compiles its forms: every ``fem.form`` of the package goes through ``compile_form``.

The kernels are compiled for this machine's processor (``-O3 -march=native``; ``-fno-math-errno``
lets sqrt be one instruction): on the default case at 1000 x 100 a residual assembles in 61 ms
against 78 ms with dolfinx's default ``-O2`` and the Jacobian in 278 ms against 306 ms (medians of
7, one process). Code built for one processor may not run on another, so these kernels are kept
in a cache directory of their own per instruction set (the processor's flags), beside dolfinx's.
"""

from __future__ import annotations

import functools
import hashlib
import platform
from pathlib import Path

from dolfinx import fem

COMPILE_ARGS = ["-O3", "-march=native", "-fno-math-errno", "-g0"]


@functools.cache
def _cpu_tag() -> str:
    """A short digest of the processor's instruction-set flags (its model where Linux's list is absent)."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
        flags = next(line for line in lines if line.startswith(("flags", "Features")))
    except (OSError, StopIteration):
        flags = platform.machine() + platform.processor()
    return hashlib.sha1(flags.encode()).hexdigest()[:10]


@functools.cache
def jit_options() -> dict:
    from dolfinx import jit

    base = Path(jit.get_options()["cache_dir"])
    return {"cffi_extra_compile_args": COMPILE_ARGS, "cache_dir": base / f"native-{_cpu_tag()}"}


def compile_form(form):
    """``fem.form`` with chutefem's compiler options."""
    return fem.form(form, jit_options=jit_options())
