"""Process-level switches for entry points (CLI, notebooks, tests, benchmarks).

The library never flips global JAX settings on import (STYLE.md, "Precision"). Entry points
call :func:`setup` once, before any JAX computation, to get float64 (FO-GPR needs it: σ_n² =
1e-6 is below float32's resolution of the unit diagonal) and the XLA CPU flag that MJX needs.

It also holds the process's cancel request: XLA cannot stop a running computation from outside,
so host callbacks (the MuJoCo C physics step, once per control step) call :func:`check_cancel`,
which raises :class:`Cancelled` once :func:`request_cancel` was called; the computation then
ends with an error within one control step. The sweep runner requests it on Ctrl-C.
"""

from __future__ import annotations

import os
import threading

__all__ = ["setup", "enable_x64", "x64_enabled", "mjx_cpu_flag_supported", "Cancelled", "CANCEL_MARK",
           "request_cancel", "clear_cancel", "cancel_requested", "check_cancel"]

# In the message of Cancelled: XLA wraps a callback's exception in its own error, whose text
# keeps this mark, so a caller can tell a requested cancel from a real failure.
CANCEL_MARK = "fogpr_jax: computation cancelled on request"
_CANCEL = threading.Event()


class Cancelled(Exception):
    """Raised in a host callback after :func:`request_cancel` (e.g. Ctrl-C during a sweep)."""


def request_cancel() -> None:
    """Ask running computations to stop at their next host callback."""
    _CANCEL.set()


def clear_cancel() -> None:
    _CANCEL.clear()


def cancel_requested() -> bool:
    return _CANCEL.is_set()


def check_cancel() -> None:
    """Raise :class:`Cancelled` if a cancel was requested (call it first in host callbacks)."""
    if _CANCEL.is_set():
        raise Cancelled(CANCEL_MARK)

# Without this flag XLA's CPU fusion emitters take minutes (or never return) on MJX's
# deep kinematic chains; with it a 20-link chain kinematics call takes ~1.7 ms.
_MJX_CPU_FLAG = "--xla_cpu_use_fusion_emitters=false"
# XLA aborts at backend start on a flag it does not know, and newer releases dropped this one
# (jaxlib 0.11.2 rejects it; the pinned 0.9.2 needs it). FOGPR_MJX_CPU_FLAG=1/0 forces it on/off.
_FLAG_MAX_JAXLIB = (0, 10)


def _jaxlib_version() -> tuple[int, ...]:
    from importlib import metadata

    try:
        v = metadata.version("jaxlib")
    except metadata.PackageNotFoundError:
        return (0,)
    return tuple(int(p) for p in v.split(".")[:2] if p.isdigit())


def mjx_cpu_flag_supported() -> bool:
    """Whether :func:`setup` adds the MJX CPU flag: ``FOGPR_MJX_CPU_FLAG`` if set, else jaxlib < 0.10."""
    forced = os.environ.get("FOGPR_MJX_CPU_FLAG")
    if forced in ("0", "1"):
        return forced == "1"
    return _jaxlib_version() < _FLAG_MAX_JAXLIB


def enable_x64(enable: bool = True) -> None:
    """Turn on JAX float64 (call at an entry point, never at library import)."""
    import jax

    jax.config.update("jax_enable_x64", enable)


def x64_enabled() -> bool:
    import jax

    return bool(jax.config.read("jax_enable_x64"))


def setup(x64: bool = True, mjx_cpu_flags: bool = True) -> None:
    """Prepare the process: XLA flags for MJX on CPU (must precede JAX backend start) and x64.

    Args:
      x64: enable float64 (the FO-GPR default precision).
      mjx_cpu_flags: add ``--xla_cpu_use_fusion_emitters=false`` to ``XLA_FLAGS`` where this
        jaxlib knows it (:func:`mjx_cpu_flag_supported`). It only takes effect if the JAX backend
        has not started yet.
    """
    if mjx_cpu_flags and mjx_cpu_flag_supported():
        flags = os.environ.get("XLA_FLAGS", "")
        if "xla_cpu_use_fusion_emitters" not in flags:
            os.environ["XLA_FLAGS"] = (flags + " " + _MJX_CPU_FLAG).strip()
    if x64:
        enable_x64(True)
