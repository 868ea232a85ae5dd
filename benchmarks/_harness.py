"""What the benchmark scripts share: a timer, where results go, and a JSON writer that records the
machine, the versions and the commit beside the numbers.

A script that sets XLA flags, thread counts or the CPU affinity does so before it imports this
module (it imports JAX).
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Mapping
from importlib import metadata
from pathlib import Path
from typing import Any, NamedTuple

import jax

from fogpr_jax import results

__all__ = ["ROOT", "Rounds", "Timing", "interleaved", "out_path", "provenance", "timeit", "write_json"]

ROOT = Path(__file__).resolve().parents[1]
_T0 = time.perf_counter()  # the script's start, near enough: provenance()["wall_s"]


class Timing(NamedTuple):
    """Wall times (s) of the timed repeats."""

    times: tuple[float, ...]

    @property
    def median(self) -> float:
        return statistics.median(self.times)

    @property
    def min(self) -> float:
        """The least disturbed repeat (on a shared machine)."""
        return min(self.times)


def timeit(f: Callable, *args, reps: int = 5, warmup: int = 1) -> Timing:
    """Wall time of ``jax.block_until_ready(f(*args))`` over ``reps`` calls after ``warmup``
    untimed ones (the first call compiles). ``f`` may also block itself and return ``None``."""
    for _ in range(warmup):
        jax.block_until_ready(f(*args))
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(f(*args))
        ts.append(time.perf_counter() - t0)
    return Timing(tuple(ts))


class Rounds(NamedTuple):
    """Seconds per call, one entry per round: wall clock and this process's CPU time (which
    leaves out the time other processes held the core)."""

    wall: list[float]
    cpu: list[float]


def interleaved(fs: Mapping[str, Callable[[], Any]], rounds: int,
                calls: Mapping[str, int] | None = None) -> dict[str, Rounds]:
    """Run every ``fs[k]()`` once per round, in turn, so that a load spike hits all variants
    alike; ratios are then best taken per round.

    Args:
      fs: callables that block until their work is done.
      rounds: number of rounds.
      calls: how many calls one ``fs[k]()`` makes (default 1): times are per call.

    Returns:
      ``{k: Rounds}``.
    """
    out = {k: Rounds([], []) for k in fs}
    for _ in range(rounds):
        for k, f in fs.items():
            n = calls[k] if calls else 1
            t0, c0 = time.perf_counter(), time.process_time()
            f()
            out[k].wall.append((time.perf_counter() - t0) / n)
            out[k].cpu.append((time.process_time() - c0) / n)
    return out


def out_path(name: str, quick: bool) -> Path:
    """``benchmarks/out/<name>_quick.json`` for a quick run (never committed), else
    ``benchmarks/results/<name>.json``."""
    if quick:
        return ROOT / "benchmarks" / "out" / f"{name}_quick.json"
    return ROOT / "benchmarks" / "results" / f"{name}.json"


def _versions() -> dict[str, str | None]:
    out = results.versions()  # what a sweep's manifest records, plus scipy (the numpy references)
    try:
        out["scipy"] = metadata.version("scipy")
    except metadata.PackageNotFoundError:
        out["scipy"] = None
    return out


def provenance() -> dict:
    """The machine and the code behind a result: versions, platform, CPUs, JAX device, date,
    load, git commit (``None`` outside a checkout), XLA flags and the command line."""
    dev = jax.devices()[0]
    git = results.git_commit(ROOT)
    return {
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "git_commit": git["commit"],
        "git_dirty": git["dirty"],
        "versions": _versions(),
        "platform": platform.platform(),
        "machine": platform.machine(),
        "processor": platform.processor(),
        "cpu_count": os.cpu_count(),
        "cpus_allowed": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "loadavg": list(os.getloadavg()),
        "device": {"platform": dev.platform, "kind": dev.device_kind, "count": jax.device_count()},
        "x64": bool(jax.config.read("jax_enable_x64")),
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "argv": sys.argv,
        "wall_s": time.perf_counter() - _T0,
    }


def write_json(path: str | os.PathLike, doc: dict, indent: int = 1) -> Path:
    """Write ``doc`` plus ``"provenance"`` (:func:`provenance`) to ``path`` atomically: a
    temporary file beside it, then ``os.replace``, so an interrupted write never leaves half a
    file (and a script that rewrites its file as rows finish keeps the last whole one)."""
    path = Path(path)
    text = json.dumps({**doc, "provenance": provenance()}, indent=indent, default=float)
    results.atomic_write_bytes(path, text.encode())
    return path
