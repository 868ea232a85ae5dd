"""Results I/O (fogpr_jax/results.py): atomic writes, loading, trace columns, status."""

import os
import stat

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from fogpr_jax import results as R
from fogpr_jax.sweep import run_sweep

from toy_task import ToyBuilder, toy_config


def test_atomic_write_leaves_no_file_when_interrupted(tmp_path, monkeypatch):
    path = tmp_path / "c" / "chunk-00000.parquet"
    table = pa.table({"a": [1, 2, 3]})

    def killed(_fd):
        raise KeyboardInterrupt("killed during write")

    monkeypatch.setattr(R.os, "fsync", killed)
    with pytest.raises(KeyboardInterrupt):
        R.write_table_atomic(path, table)
    assert not path.exists() and list(path.parent.iterdir()) == []
    monkeypatch.undo()
    R.write_table_atomic(path, table)
    assert pq.read_table(path).equals(table)
    assert [p.name for p in path.parent.iterdir()] == ["chunk-00000.parquet"]


def test_atomic_write_replaces_an_existing_file_whole(tmp_path):
    path = tmp_path / "x.bin"
    R.atomic_write_bytes(path, b"old contents")
    R.atomic_write_bytes(path, b"new")
    assert path.read_bytes() == b"new"


def test_atomic_write_gives_the_mode_a_plain_open_would(tmp_path):
    mask = os.umask(0o022)
    try:
        path = tmp_path / "x.json"
        R.atomic_write_bytes(path, b"{}")
        assert stat.S_IMODE(path.stat().st_mode) == 0o644  # not mkstemp's 0600
    finally:
        os.umask(mask)


def test_trace_columns_round_trip_as_2d_arrays(tmp_path):
    tr = np.arange(12.0).reshape(4, 3)
    t = pa.table({"combo": np.zeros(4, np.int32), "item": np.array([3, 1, 2, 0]),
                  "tr": pa.FixedSizeListArray.from_arrays(pa.array(tr.reshape(-1)), 3)})
    R.write_table_atomic(R.chunk_path(tmp_path, 0, 0), t)
    d = R.to_numpy(R.load_results(tmp_path))
    np.testing.assert_array_equal(d["item"], [0, 1, 2, 3])  # sorted by (combo, item)
    np.testing.assert_array_equal(d["tr"], tr[[3, 1, 2, 0]])


def test_load_results_of_a_partial_sweep_and_status(tmp_path):
    out = tmp_path / "r"
    with pytest.raises(KeyboardInterrupt):
        run_sweep(toy_config(), ToyBuilder(fail_on_call=4), out, progress=False)
    st = R.sweep_status(out)
    assert st == {"done": 3, "total": 8, "complete": False}
    t = R.load_results(out)
    assert t.num_rows == 15 and sorted(set(t.column("item").to_pylist())) == list(range(15))
    run_sweep(toy_config(), ToyBuilder(), out, resume=True, progress=False)
    assert R.sweep_status(out)["complete"]
    assert R.load_results(out, columns=["item", "success"]).column_names == ["item", "success"]


def test_loading_a_directory_without_results_names_the_fix(tmp_path):
    with pytest.raises(FileNotFoundError, match="run a sweep"):
        R.load_results(tmp_path)
    with pytest.raises(FileNotFoundError, match="manifest.json"):
        R.load_manifest(tmp_path)


def test_versions_report_installed_packages():
    import jax
    import pyarrow

    v = R.versions()
    assert v["jax"] == jax.__version__ and v["pyarrow"] == pyarrow.__version__
    assert v["python"].count(".") == 2
