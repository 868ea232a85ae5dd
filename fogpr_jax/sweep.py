"""The sweep runner: structural axes looped, numeric axes and seeds vmapped, chunked, sharded.

The runner is generic: it knows nothing of GPs or MuJoCo. A task is built per structural combo
by ``build_fn(structural: dict) -> Task``; its ``run(params_batch, keys)`` maps a batch of params
(every leaf of ``default_params`` stacked to shape (B,)) and B PRNG keys to per-rollout metrics
``{name: (B,) or (B, T)}``. For each combo the work (``prod(len(numeric axes)) * len(seeds)``
rollouts, seeds innermost) is cut into chunks of ``chunk_size``; each chunk is one call of the
same compiled program (the last chunk padded), its batch sharded over the local devices on a
``("batch",)`` mesh, and written to its own Parquet file atomically. Chunk boundaries depend only
on the config, never on the device count, so a sweep can resume on another machine.

Rollout ``item`` i of a combo has key ``jax.random.key(seed)``: two points of a sweep with the
same seed share their random stream (common random numbers, fair comparisons).

With ``distributed.enabled`` each process of a ``jax.distributed`` job runs the chunks
``j % process_count == process_index`` on its own devices into a shared results directory.

Ctrl-C (SIGINT, in the main thread) stops a sweep promptly and loses nothing finished: each
chunk is computed in a worker thread while the main thread waits, so the signal is seen at once
(Python runs signal handlers only in the main thread, and only between bytecodes; a thread
blocked in XLA would see it when the chunk ends). The first Ctrl-C asks the chunk in flight to
cancel (host callbacks raise, see :func:`fogpr_jax._runtime.check_cancel`: the MuJoCo C physics
ends within one control step; a chunk without callbacks, or still compiling, runs to its end and
is then written), writes every chunk that finished, and raises :class:`SweepInterrupted`. A
second Ctrl-C raises it at once, leaving the chunk in flight to a daemon thread.
"""

from __future__ import annotations

import atexit
import datetime as _dt
import logging
import math
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Mapping, NamedTuple, Sequence, TextIO

import numpy as np
import pyarrow as pa
import yaml

from fogpr_jax import _runtime
from fogpr_jax import config as _config
from fogpr_jax import results as _results
from fogpr_jax.config import SweepSpec
from fogpr_jax.progress import Progress
from fogpr_jax.task import Task  # the builder's contract; kept importable as sweep.Task

__all__ = [
    "Task",
    "SweepError",
    "SweepInterrupted",
    "SweepResult",
    "Combo",
    "plan_sweep",
    "run_sweep",
    "item_table",
    "params_batch",
    "seed_keys",
    "batch_sharding",
]


class SweepError(RuntimeError):
    """A results directory that does not fit the sweep, or a task that broke the contract."""


class SweepResult(NamedTuple):
    out_dir: Path
    chunks_run: int
    chunks_skipped: int
    rows_written: int
    n_devices: int


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped the sweep; every chunk that finished is on disk (resume to finish).

    Attributes:
      result: what was done (:class:`SweepResult`; ``chunks_run`` counts chunks written now).
      chunks_left: chunks of this process still to compute.
      abandoned: a second Ctrl-C left the chunk in flight running in a daemon thread (it is
        not written); a process should then end with ``os._exit`` rather than wait for it.
    """

    def __init__(self, result: SweepResult, chunks_left: int, abandoned: bool = False):
        super().__init__(f"sweep interrupted: {result.chunks_run + result.chunks_skipped} chunks "
                         f"done, {chunks_left} left in {result.out_dir}")
        self.result, self.chunks_left, self.abandoned = result, chunks_left, abandoned


class Combo(NamedTuple):
    """One structural combination: its index, flat structural values, task and chunk count."""

    index: int
    structural: Mapping[str, Any]
    task: Task
    n_items: int
    n_chunks: int


def _as_spec(cfg) -> SweepSpec:
    return cfg if isinstance(cfg, SweepSpec) else _config.resolve(cfg)


def plan_sweep(cfg: Mapping | SweepSpec, build_fn: Callable[[dict], Task]) -> tuple[SweepSpec, list[Combo]]:
    """Resolve the config and build every combo's task, validating numeric keys against its params.

    Nothing is written: a bad config fails here, before any output exists.
    """
    spec = _as_spec(cfg)
    combos = []
    n = spec.n_numeric
    for i, flat in enumerate(spec.combos()):
        task = build_fn(spec.nested(flat))
        if not (hasattr(task, "default_params") and callable(getattr(task, "run", None))):
            raise SweepError(f"build_fn must return a Task(default_params, run), got {type(task)}")
        _config.validate_params(spec, task.default_params, flat)
        combos.append(Combo(i, flat, task, n, math.ceil(n / spec.chunk_size)))
    return spec, combos


def item_table(spec: SweepSpec, items: np.ndarray) -> dict[str, np.ndarray]:
    """Numeric-axis values and seed of each item index (seeds vary fastest).

    Args:
      items: (B,) int item indices in ``[0, spec.n_numeric)``.
    Returns:
      ``{axis key: (B,) values, "seed": (B,) int64}``.
    """
    shape = [len(v) for _, v in spec.numeric_axes] + [len(spec.seeds)]
    idx = np.unravel_index(np.asarray(items, dtype=np.int64), shape)
    out = {}
    for (key, vals), ix in zip(spec.numeric_axes, idx[:-1]):
        out[key] = np.asarray(vals)[ix]
    out["seed"] = np.asarray(spec.seeds, dtype=np.int64)[idx[-1]]
    return out


def _leaf_dtype(leaf) -> np.dtype:
    import jax

    return np.dtype(jax.dtypes.canonicalize_dtype(np.asarray(leaf).dtype))


def params_batch(spec: SweepSpec, default_params: Any, values: Mapping[str, np.ndarray], size: int):
    """Stack ``default_params`` to (size,) leaves, with pinned config values and axis values set.

    Args:
      values: ``item_table`` output for the batch (axis key -> (size,) values).
    Returns:
      a pytree like ``default_params`` of numpy arrays with leading dimension ``size``.
    """
    import jax

    by_path = {}
    for k, v in spec.numeric.items():
        by_path[_config.param_path(k)] = np.full(size, v)
    for k, _ in spec.numeric_axes:
        by_path[_config.param_path(k)] = np.asarray(values[k])

    def fill(path, leaf):
        p = _config.dotted_path(path)
        dt = _leaf_dtype(leaf)
        if p in by_path:
            return by_path[p].astype(dt)
        arr = np.asarray(leaf, dtype=dt)
        return np.broadcast_to(arr, (size,) + arr.shape).copy()

    return jax.tree_util.tree_map_with_path(fill, default_params)


def seed_keys(seeds: np.ndarray):
    """(B,) typed PRNG keys ``jax.random.key(seed)``."""
    import jax

    return jax.vmap(jax.random.key)(np.asarray(seeds))


def batch_sharding(devices: Sequence):
    """``NamedSharding`` splitting the leading (batch) axis over ``devices``."""
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    return NamedSharding(Mesh(np.asarray(devices), ("batch",)), PartitionSpec("batch"))


def _init_distributed(spec: SweepSpec) -> None:
    import jax

    d = spec.distributed
    if d is None:
        return
    initialized = getattr(jax.distributed, "is_initialized", None)
    if initialized is not None and initialized():
        return
    jax.distributed.initialize(**{k: v for k, v in d._asdict().items() if v is not None})


def _column(values: np.ndarray, n: int) -> pa.Array:
    a = np.asarray(values)
    if a.ndim == 1:
        return pa.array(a)
    if a.ndim == 2:
        return pa.FixedSizeListArray.from_arrays(pa.array(a.reshape(-1)), a.shape[1])
    raise SweepError(f"metric of shape {a.shape}: only (B,) or (B, T) metrics can be stored")


def _chunk_table(spec: SweepSpec, combo: Combo, items: np.ndarray, values: Mapping,
                 metrics: Mapping[str, np.ndarray]) -> pa.Table:
    n = len(items)
    cols: dict[str, pa.Array] = {"combo": pa.array(np.full(n, combo.index, dtype=np.int32))}
    for key, _ in spec.structural_axes:
        cols[key] = pa.array([combo.structural[key]] * n)
    for key, _ in spec.numeric_axes:
        cols[key] = pa.array(np.asarray(values[key]))
    cols["seed"] = pa.array(values["seed"])
    cols["item"] = pa.array(np.asarray(items, dtype=np.int64))
    for name, arr in metrics.items():
        if name in cols:
            raise SweepError(f"metric {name!r} clashes with a column of the same name; rename it")
        cols[name] = _column(arr, n)
    return pa.table(cols)


def _prepare_out_dir(out_dir: Path, spec: SweepSpec, combos: list[Combo], resume: bool,
                     writer: bool, devices, manifest_wait_s: float = 600.0) -> None:
    manifest_path = out_dir / _results.MANIFEST
    if not writer:
        # Other processes of a distributed job wait for process 0's manifest, then check it.
        deadline = time.monotonic() + manifest_wait_s
        while not manifest_path.is_file():
            if time.monotonic() > deadline:
                raise SweepError(f"process 0 wrote no {manifest_path} within {manifest_wait_s} s; "
                                 "is the results directory on a filesystem shared by all processes?")
            time.sleep(0.2)
        old = _results.load_manifest(out_dir)
        if old.get("fingerprint") != spec.fingerprint():
            raise SweepError(_different_config_text(out_dir, old.get("fingerprint"),
                                                    spec.fingerprint()))
        return
    if manifest_path.is_file():
        old = _results.load_manifest(out_dir)
        if old.get("fingerprint") != spec.fingerprint():
            raise SweepError(_different_config_text(out_dir, old.get("fingerprint"),
                                                    spec.fingerprint()))
        if not resume:
            raise SweepError(f"{out_dir} already holds results of this config; pass resume=True "
                             "(`fogpr sweep CONFIG --out DIR --resume`) to finish it, or choose "
                             "another --out")
        if not (out_dir / "config.yaml").is_file():  # killed between the two writes
            _write_config_yaml(out_dir, spec)
        return
    if out_dir.exists() and any(out_dir.iterdir()):
        raise SweepError(f"{out_dir} exists and is not a results directory (no "
                         f"{_results.MANIFEST}); choose an empty or new --out")
    out_dir.mkdir(parents=True, exist_ok=True)
    manifest = {
        "fingerprint": spec.fingerprint(),
        "config": _plain(spec.source),
        "spec": spec.to_json(),
        "axis_keys": list(spec.axis_keys),
        "structural_axes": [k for k, _ in spec.structural_axes],
        "numeric_axes": [k for k, _ in spec.numeric_axes],
        "seeds": list(spec.seeds),
        "chunk_size": spec.chunk_size,
        "combos": [{"index": c.index, "n_items": c.n_items, "n_chunks": c.n_chunks,
                    "structural": dict(c.structural),
                    "axis_values": {k: c.structural[k] for k, _ in spec.structural_axes}}
                   for c in combos],
        "versions": _results.versions(),
        "git": _results.git_commit(),
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(),
        "devices": [str(d) for d in devices],
    }
    _results.write_manifest(out_dir, manifest)
    _write_config_yaml(out_dir, spec)


def _different_config_text(out_dir: Path, theirs: str | None, ours: str) -> str:
    import shlex

    d = shlex.quote(str(out_dir))
    cfg = shlex.quote(str(out_dir / "config.yaml"))
    fresh = shlex.quote(f"{str(out_dir).rstrip('/')}-{ours}")
    return (f"{out_dir} holds results of a different config (fingerprint {theirs}, this config "
            f"{ours}); its results are kept. To run this config, pass a new directory, e.g. "
            f"--out {fresh}. To finish the sweep it holds, resume it with its own saved config: "
            f"fogpr sweep {cfg} --out {d} --resume")


def _write_config_yaml(out_dir: Path, spec: SweepSpec) -> None:
    _results.atomic_write_bytes(out_dir / "config.yaml",
                                yaml.safe_dump(_plain(spec.source), sort_keys=False).encode())


def _plain(x):
    if isinstance(x, Mapping):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


def _clean_tmp(out_dir: Path, combo: int, mine: set[int]) -> None:
    d = _results.combo_dir(out_dir, combo)
    if not d.is_dir():
        return
    for p in d.glob(".chunk-*.tmp"):
        try:
            chunk = int(p.name.split(".")[1].split("-")[1])
        except (IndexError, ValueError):
            continue
        if chunk in mine:
            p.unlink(missing_ok=True)


class _Interrupts:
    """SIGINT while a sweep runs: counted, never raised by the first one (so never lost inside
    library code); the second raises KeyboardInterrupt. Only in the main thread."""

    def __init__(self):
        self.count = 0
        self._prev = None
        self._installed = False

    def _handler(self, signum, frame):
        self.count += 1
        if self.count >= 2:
            raise KeyboardInterrupt

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._prev = signal.getsignal(signal.SIGINT)
            signal.signal(signal.SIGINT, self._handler)
            self._installed = True
        return self

    def __exit__(self, *exc):
        if self._installed:
            signal.signal(signal.SIGINT, self._prev if self._prev is not None else signal.SIG_DFL)
        return False


class _QuietCancel(logging.Filter):
    """Drop jax's 'pure_callback failed' log of a requested cancel (it is not an error)."""

    def filter(self, record):
        exc = record.exc_info[1] if record.exc_info else None
        return not isinstance(exc, _runtime.Cancelled)


_ABANDONED: list[threading.Thread] = []


@atexit.register
def _join_abandoned() -> None:
    # A daemon thread still inside XLA when the interpreter finalises aborts the process; let it
    # end first (the cancel request stays set, so callback tasks end within a control step).
    for th in _ABANDONED:
        th.join()


class _Abandon(Exception):
    pass


def _compute(fn: Callable[[], Any], stop: _Interrupts, say: Callable[[str], None]):
    """``fn()`` in a worker thread; returns its value, or ``None`` if it was cancelled.

    Raises:
      _Abandon on a second Ctrl-C (the worker is left running); whatever ``fn`` raised.
    """
    box: dict[str, Any] = {}

    def work():
        try:
            box["out"] = fn()
        except BaseException as e:  # handed to the main thread
            box["err"] = e

    th = threading.Thread(target=work, name="fogpr-sweep-chunk", daemon=True)
    th.start()
    cancelled = False
    try:
        while th.is_alive():
            th.join(0.05)
            if stop.count and not cancelled:
                cancelled = True
                _runtime.request_cancel()
                say("fogpr: Ctrl-C: stopping; finished chunks are kept, the chunk in flight is "
                    "cancelled (a task without host callbacks finishes it and keeps it). "
                    "Ctrl-C again to quit at once.")
    except KeyboardInterrupt:
        _runtime.request_cancel()
        _ABANDONED.append(th)
        raise _Abandon from None
    if "err" in box:
        err = box["err"]
        if cancelled and (isinstance(err, _runtime.Cancelled) or _runtime.CANCEL_MARK in str(err)):
            return None
        raise err
    return box["out"]


def run_sweep(cfg: Mapping | SweepSpec, build_fn: Callable[[dict], Task],
              out_dir: str | Path | None = None, *, resume: bool = False,
              devices: Sequence | None = None, progress: bool = True,
              stream: TextIO | None = sys.stderr, process_index: int | None = None,
              process_count: int | None = None) -> SweepResult:
    """Run a sweep into ``out_dir`` (default: the config's ``output.dir``).

    Args:
      cfg: a config dict (validated here) or a resolved :class:`SweepSpec`.
      build_fn: ``build_fn(structural nested dict) -> Task``.
      out_dir: results directory; must be new/empty unless ``resume``.
      resume: continue a sweep of the same config, skipping chunks already on disk.
      devices: devices to shard each batch over (default: all local devices).
      progress: draw a progress bar on ``stream``.
      process_index, process_count: this process's share of the chunks (default: from
        ``jax.distributed`` when the config enables it, else 0 of 1).
    Returns:
      :class:`SweepResult` (chunks computed now / found done, rows written, devices used).
    Raises:
      ConfigError for a bad config and SweepError for an unsuitable ``out_dir``, both before
      anything is written. :class:`SweepInterrupted` (a ``KeyboardInterrupt``) after Ctrl-C,
      with every finished chunk written (see the module docstring).
    """
    cb_log = logging.getLogger("jax._src.callback")
    quiet = _QuietCancel()
    cb_log.addFilter(quiet)
    for th in list(_ABANDONED):  # a chunk left by an earlier interrupted sweep
        th.join()
        _ABANDONED.remove(th)
    _runtime.clear_cancel()
    try:
        with _Interrupts() as stop:
            return _run(cfg, build_fn, out_dir, resume, devices, progress, stream, process_index,
                        process_count, stop)
    finally:
        cb_log.removeFilter(quiet)
        if not _ABANDONED:
            _runtime.clear_cancel()


def _run(cfg, build_fn, out_dir, resume, devices, progress, stream, process_index, process_count,
         stop: _Interrupts) -> SweepResult:
    import jax

    spec, combos = plan_sweep(cfg, build_fn)
    out_dir = Path(out_dir if out_dir is not None else spec.output_dir)
    if process_index is None:
        _init_distributed(spec)
        process_index, process_count = jax.process_index(), jax.process_count()
    process_count = process_count or 1
    if not 0 <= process_index < process_count:
        raise ValueError(f"process_index must be in [0, {process_count}), got {process_index}")
    devices = list(devices) if devices is not None else jax.local_devices()
    n_dev = len(devices)
    if stop.count:  # Ctrl-C while the tasks were built: stop before writing anything
        raise SweepInterrupted(SweepResult(out_dir, 0, 0, 0, n_dev),
                               sum(c.n_chunks for c in combos))
    _prepare_out_dir(out_dir, spec, combos, resume, process_index == 0, devices)

    # Global chunk order (combo, chunk); process p takes every process_count-th one.
    work = [(c, k) for c in combos for k in range(c.n_chunks)]
    mine = [w for j, w in enumerate(work) if j % process_count == process_index]
    done = {c.index: _results.completed_chunks(out_dir, c.index) for c in combos}
    for c in combos:
        _clean_tmp(out_dir, c.index, {k for cc, k in mine if cc.index == c.index})
    todo = [(c, k) for c, k in mine if k not in done[c.index]]

    def n_rows(c, k):
        return min(spec.chunk_size, c.n_items - k * spec.chunk_size)

    total = sum(n_rows(c, k) for c, k in mine)
    bar = Progress(total, initial=total - sum(n_rows(c, k) for c, k in todo),
                   desc=f"sweep {out_dir.name}", stream=stream if progress else None)
    padded = math.ceil(spec.chunk_size / n_dev) * n_dev
    sharding = batch_sharding(devices)
    rows = 0
    written = 0

    def say(text):
        if stream is not None:
            stream.write(("\n" if bar._tty else "") + text + "\n")
            stream.flush()

    def interrupted(abandoned=False):
        bar.close()
        res = SweepResult(out_dir, written, len(mine) - len(todo), rows, n_dev)
        return SweepInterrupted(res, len(todo) - written, abandoned)

    for c, k in todo:
        if stop.count:
            raise interrupted()
        start = k * spec.chunk_size
        n = n_rows(c, k)
        items = np.arange(start, start + n, dtype=np.int64)
        # Pad with copies of the last item: the shape (and so the program) stays the same.
        padded_items = np.concatenate([items, np.full(padded - n, items[-1])])
        values = item_table(spec, padded_items)
        batch = params_batch(spec, c.task.default_params, values, padded)
        batch = jax.device_put(batch, sharding)
        keys = jax.device_put(seed_keys(values["seed"]), sharding)
        try:  # Task.run is jitted by its builder
            out = _compute(lambda: jax.device_get(c.task.run(batch, keys)), stop, say)
        except _Abandon:
            raise interrupted(abandoned=True) from None
        if out is None:  # cancelled by Ctrl-C
            raise interrupted()
        if hasattr(out, "_asdict"):  # a NamedTuple of metrics
            out = out._asdict()
        if not isinstance(out, Mapping):
            raise SweepError(f"Task.run must return a dict (or NamedTuple) of metrics, got "
                             f"{type(out).__name__}")
        metrics = {}
        for name, arr in out.items():
            arr = np.asarray(arr)
            if arr.ndim == 0 or arr.shape[0] != padded:
                raise SweepError(f"metric {name!r} has shape {arr.shape}; Task.run must return "
                                 f"({padded},) or ({padded}, T) arrays for a batch of {padded}")
            metrics[name] = arr[:n]
        table = _chunk_table(spec, c, items, {kk: v[:n] for kk, v in values.items()}, metrics)
        _results.write_table_atomic(_results.chunk_path(out_dir, c.index, k), table)
        rows += n
        written += 1
        bar.update(n)
    if stop.count:  # Ctrl-C during the last chunk: it is written, but the user asked to stop
        raise interrupted()
    bar.close()
    return SweepResult(out_dir, len(todo), len(mine) - len(todo), rows, n_dev)
