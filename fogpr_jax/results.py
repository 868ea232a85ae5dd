"""Results on disk: Parquet chunk files written atomically, the manifest, and loading.

Layout of a results directory::

    OUT/manifest.json           resolved config, fingerprint, versions, git commit, seeds, combos
    OUT/config.yaml             the config as given (after overrides)
    OUT/combo-000/chunk-00000.parquet   one row per rollout: axis values, seed, item, metrics
    OUT/combo-000/chunk-00001.parquet   ...

A chunk file appears only complete (written to a temporary name, then ``os.replace``), so a
killed sweep leaves either a whole chunk or nothing (plus a stray ``.tmp`` that resume deletes).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from importlib import metadata
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

__all__ = [
    "MANIFEST",
    "CHUNK_GLOB",
    "chunk_path",
    "combo_dir",
    "atomic_write_bytes",
    "write_table_atomic",
    "write_manifest",
    "load_manifest",
    "completed_chunks",
    "load_results",
    "to_numpy",
    "versions",
    "git_commit",
    "sweep_status",
]

MANIFEST = "manifest.json"
CHUNK_GLOB = "chunk-*.parquet"
_PACKAGES = ("fogpr_jax", "jax", "jaxlib", "numpy", "mujoco", "mujoco-mjx", "optax", "pyarrow",
             "warp-lang", "pyyaml", "matplotlib")


def combo_dir(out_dir: str | Path, combo: int) -> Path:
    return Path(out_dir) / f"combo-{combo:03d}"


def chunk_path(out_dir: str | Path, combo: int, chunk: int) -> Path:
    return combo_dir(out_dir, combo) / f"chunk-{chunk:05d}.parquet"


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file in the same folder, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        # mkstemp creates 0600; results get the mode open() would give them (0666 & ~umask)
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_table_atomic(path: str | Path, table: pa.Table) -> None:
    """Write a Parquet file atomically (a reader never sees a partial file)."""
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    atomic_write_bytes(path, sink.getvalue().to_pybytes())


def versions() -> dict[str, str | None]:
    """Installed versions of the packages that shape the results, plus Python's."""
    out: dict[str, str | None] = {"python": sys.version.split()[0]}
    for p in _PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = None
    return out


def git_commit(path: str | Path | None = None) -> dict[str, Any]:
    """``{"commit": sha or None, "dirty": bool or None}`` of the repository holding ``path``."""
    path = Path(path or Path(__file__).resolve().parent)
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=path, capture_output=True,
                             text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=path, capture_output=True, text=True, timeout=10,
                               check=True).stdout.strip() != ""
        return {"commit": sha, "dirty": dirty}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def write_manifest(out_dir: str | Path, manifest: Mapping[str, Any]) -> None:
    atomic_write_bytes(Path(out_dir) / MANIFEST,
                       json.dumps(manifest, indent=2, sort_keys=True, default=str).encode())


def load_manifest(out_dir: str | Path) -> dict[str, Any]:
    """The sweep's manifest (raises FileNotFoundError with a hint if ``out_dir`` has none)."""
    p = Path(out_dir) / MANIFEST
    if not p.is_file():
        raise FileNotFoundError(f"{out_dir} has no {MANIFEST}: is it a results directory written "
                                "by `fogpr sweep`/`fogpr_jax.sweep.run_sweep`?")
    return json.loads(p.read_text())


def completed_chunks(out_dir: str | Path, combo: int) -> set[int]:
    """Indices of the chunk files present for ``combo``."""
    d = combo_dir(out_dir, combo)
    if not d.is_dir():
        return set()
    return {int(p.stem.split("-")[1]) for p in d.glob(CHUNK_GLOB)}


def sweep_status(out_dir: str | Path) -> dict[str, Any]:
    """``{"done": chunks written, "total": chunks planned, "complete": bool}``."""
    m = load_manifest(out_dir)
    done = sum(len(completed_chunks(out_dir, c["index"])) for c in m["combos"])
    total = sum(c["n_chunks"] for c in m["combos"])
    return {"done": done, "total": total, "complete": done == total}


def load_results(out_dir: str | Path, columns: list[str] | None = None) -> pa.Table:
    """All rows of a results directory, sorted by (combo, item).

    Args:
      out_dir: a directory written by ``run_sweep``.
      columns: optional subset of columns.
    Returns:
      a ``pyarrow.Table``; trace metrics are fixed-size-list columns (see :func:`to_numpy`).
    """
    out_dir = Path(out_dir)
    files = sorted(out_dir.glob(f"combo-*/{CHUNK_GLOB}"))
    if not files:
        raise FileNotFoundError(f"no result chunks under {out_dir} (expected "
                                f"combo-*/{CHUNK_GLOB}); run a sweep into it first")
    tables = [pq.read_table(f, columns=columns) for f in files]
    t = pa.concat_tables(tables, promote_options="default")
    if "combo" in t.column_names and "item" in t.column_names:
        t = t.sort_by([("combo", "ascending"), ("item", "ascending")])
    return t


def to_numpy(table: pa.Table) -> dict[str, np.ndarray]:
    """Columns as numpy arrays; fixed-size-list (trace) columns become (N, T) arrays."""
    out = {}
    for name in table.column_names:
        col = table.column(name).combine_chunks()
        if pa.types.is_fixed_size_list(col.type):
            size = col.type.list_size
            out[name] = col.flatten().to_numpy(zero_copy_only=False).reshape(-1, size)
        else:
            out[name] = col.to_numpy(zero_copy_only=False)
    return out
