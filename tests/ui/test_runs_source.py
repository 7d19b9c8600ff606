"""Run folders as the page reads them: frames streamed from the npz, samples, refusals."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import make_run
from flocking.base.errors import UsageError


def test_frames_are_read_one_chunk_at_a_time_and_equal_the_file(tmp_path):
    from flocking.ui.frames import NpzFrames

    folder = make_run(tmp_path / "r", n=7, frames=50, dim=3)
    with np.load(folder / "trajectory.npz") as z:
        q = z["q"]
    f = NpzFrames(folder / "trajectory.npz", "q")
    try:
        assert f.shape == q.shape
        np.testing.assert_array_equal(f.read(10, 5), q[10:15])
        np.testing.assert_array_equal(f.read(0, 3), q[0:3])  # backwards
        np.testing.assert_array_equal(f.read(48, 10), q[48:])  # clipped at the end
    finally:
        f.close()


def test_source_describes_and_chunks(tmp_path):
    from flocking.ui.runs import CHUNK, RunSource

    folder = make_run(tmp_path / "r", n=5, frames=CHUNK + 3)
    src = RunSource(folder)
    try:
        d = src.describe()
        assert (d["n"], d["dim"], d["frames"], d["colour"]) == (5, 2, CHUNK + 3, "case")
        assert d["metrics"]["nested.value"] == 2.5
        with np.load(folder / "trajectory.npz") as z:
            q, case = z["q"], z["case"]
        data = src.chunk_bytes(1)
        got = np.frombuffer(data[: 3 * 5 * 2 * 4], "<f4").reshape(3, 5, 2)
        np.testing.assert_array_equal(got, q[CHUNK:].astype(np.float32))
        cases = np.frombuffer(data[3 * 5 * 2 * 4 :], np.int8)
        np.testing.assert_array_equal(cases, case[CHUNK:].ravel())
    finally:
        src.close()


def test_a_million_agents_open_as_a_sample(tmp_path):
    from flocking.ui.runs import MAX_DRAWN, RunSource

    folder = make_run(tmp_path / "big", n=1_000_000, frames=2, case=False)
    src = RunSource(folder)
    try:
        d = src.describe()
        assert d["sampled"] and d["drawn"] == MAX_DRAWN and d["n"] == 1_000_000
        assert len(src.chunk_bytes(0)) == 2 * MAX_DRAWN * 2 * 4
        with np.load(folder / "trajectory.npz") as z:
            expected = z["q"][1][src.drawn].astype(np.float32)
        np.testing.assert_array_equal(src.frames_array(1, 1)[0][0], expected)
    finally:
        src.close()


def test_refusals(tmp_path):
    from flocking.ui.runs import open_runs

    with pytest.raises(UsageError, match="no such folder"):
        open_runs([str(tmp_path / "missing")])
    (tmp_path / "empty").mkdir()
    with pytest.raises(UsageError, match="not a run folder"):
        open_runs([str(tmp_path / "empty")])
    folder = make_run(tmp_path / "partial")
    (folder / "complete.json").unlink()
    with pytest.raises(UsageError, match="incomplete"):
        open_runs([str(folder)])
