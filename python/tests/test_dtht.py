"""volstream.dtht: builds from arrays and series, extract and play against numpy and the CLI."""
import csv

import numpy as np
import pytest

import volstream
from conftest import blobs, no_files, write_nrrd

PLAY_KEYS = ["step", "bytes_read", "voxels_added", "voxels_removed", "ms"]


def series(steps=5, shape=(8, 12, 16)):
    """A field drifting over time: each step differs a little from the last."""
    base = blobs(shape, seed=1)
    return [np.ascontiguousarray(base + np.float32(0.05 * t) * blobs(shape, seed=t + 2))
            for t in range(steps)]


def test_lambda_zero_extracts_every_step_exactly(tmp_path):
    s = series()
    summary = volstream.dtht.build(s, tmp_path / "s.dtht", lam=0.0, brick=8)
    assert summary["steps"] == 5 and summary["voxels_per_step"] == s[0].size
    lo, hi = min(a.min() for a in s), max(a.max() for a in s)
    assert summary["value_range"] == pytest.approx((lo, hi))
    d = volstream.dtht.open(tmp_path / "s.dtht")
    assert d.dims == (16, 12, 8) and d.steps == 5 and d.bins == 100 and d.brick == 8
    for t in range(5):
        c = d.extract(t)
        assert c.dtype == np.float32 and c.shape == s[t].shape
        np.testing.assert_array_equal(c, s[t])


def test_error_is_bounded_by_lambda_and_range_masks(tmp_path):
    s = series()
    lam = 0.05
    volstream.dtht.build(np.stack(s), tmp_path / "s.dtht", lam=lam, bins=20, brick=8)
    d = volstream.dtht.open(tmp_path / "s.dtht")
    lo, hi = d.value_range
    for t in range(5):
        c = d.extract(t)
        assert np.abs(c.astype(np.float64) - s[t]).max() <= lam * (hi - lo) * (1 + 1e-6)
    mid = (lo + hi) / 2
    part = d.extract(2, range=(mid, hi))
    kept = ~np.isnan(part)
    assert 0 < kept.sum() < part.size
    # Whole bins are kept: everything at or above mid is there, and nothing far below it.
    full = d.extract(2)
    assert kept[full >= mid + (hi - lo) / 20].all()
    assert not kept[full < mid - (hi - lo) / 20].any()


def test_list_and_4d_array_and_files_build_the_same_store(tmp_path, cli):
    s = series()
    a = volstream.dtht.build(s, tmp_path / "a.dtht", brick=8)
    b = volstream.dtht.build(np.stack(s), tmp_path / "b.dtht", brick=8)
    folder = tmp_path / "steps"
    folder.mkdir()
    for t, v in enumerate(s):
        write_nrrd(folder / f"step{t}.nrrd", v)
    c = volstream.dtht.build(str(folder), tmp_path / "c.dtht", brick=8)
    for k in ("active_bytes", "forward_bytes", "active_voxels", "arrow_voxels", "file_bytes"):
        assert a[k] == b[k] == c[k], k
    cli("dtht", "build", folder, "-o", tmp_path / "cli.dtht", "--brick", 8)
    d = volstream.dtht.open(tmp_path / "a.dtht")
    for t in (0, 3):
        cli("dtht", "extract", tmp_path / "cli.dtht", "--time", t, "-o", tmp_path / "e.nrrd")
        np.testing.assert_array_equal(volstream.open(tmp_path / "e.nrrd").read(), d.extract(t))


def test_play_yields_the_csv_rows_of_the_cli(tmp_path, cli):
    s = series()
    volstream.dtht.build(s, tmp_path / "s.dtht", brick=8)
    d = volstream.dtht.open(tmp_path / "s.dtht")
    lo, hi = d.value_range
    rng = (lo + 0.3 * (hi - lo), hi)
    for mode in ("differential", "direct"):
        rows = list(d.play(0, 4, range=rng, mode=mode))
        assert [r["step"] for r in rows] == [0, 1, 2, 3, 4]
        assert all(list(r) == PLAY_KEYS for r in rows)
        cli("dtht", "play", tmp_path / "s.dtht", "--range", f"{rng[0]!r}:{rng[1]!r}",
            "--mode", mode, "--csv", tmp_path / "p.csv")
        with open(tmp_path / "p.csv") as f:
            ref = list(csv.DictReader(f))
        assert list(ref[0]) == PLAY_KEYS
        for mine, theirs in zip(rows, ref):
            for k in ("step", "bytes_read", "voxels_added", "voxels_removed"):
                assert mine[k] == int(theirs[k]), (mode, k)
    back = [r["step"] for r in d.play(4, 1)]
    assert back == [4, 3, 2, 1]


def test_progress_and_cancel(tmp_path):
    s = series()
    seen = []
    volstream.dtht.build(s, tmp_path / "ok.dtht", brick=8, progress=seen.append)
    assert seen[-1] == pytest.approx(1.0) and seen == sorted(seen)
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(volstream.Cancelled):
        volstream.dtht.build(s, out / "c.dtht", progress=lambda f: f < 0.5)
    assert no_files(out)


def test_bad_input_raises_error(tmp_path):
    s = series()
    out = tmp_path / "x.dtht"
    with pytest.raises(volstream.Error, match="shape"):
        volstream.dtht.build([s[0], s[1][:4]], out)
    with pytest.raises(volstream.Error, match="4D"):
        volstream.dtht.build(s[0], out)
    with pytest.raises(volstream.Error):
        volstream.dtht.build([], out)
    with pytest.raises(volstream.Error):
        volstream.dtht.build([s[0].astype(np.complex64)] * 2, out)
    with pytest.raises(volstream.Error, match="keyframes"):
        volstream.dtht.build(s, out, keyframes="sometimes")
    with pytest.raises(volstream.Error):
        volstream.dtht.build(s, out, bins=0)
    with pytest.raises(volstream.Error, match="progress"):
        volstream.dtht.build(s, out, progress="yes")
    with pytest.raises(volstream.Error):
        volstream.dtht.build(s, out, codec="rar")
    with pytest.raises(volstream.Error):
        volstream.dtht.build(tmp_path / "missing", out)
    assert not out.exists()
    with pytest.raises(volstream.Error, match="missing.dtht"):
        volstream.dtht.open(tmp_path / "missing.dtht")
    (tmp_path / "junk.dtht").write_bytes(b"DTHT" + b"\1" * 600)
    with pytest.raises(volstream.Error, match="junk.dtht"):
        volstream.dtht.open(tmp_path / "junk.dtht")
    volstream.dtht.build(s, out, brick=8)
    d = volstream.dtht.open(out)
    with pytest.raises(volstream.Error, match="step"):
        d.extract(5)
    with pytest.raises(volstream.Error, match="range"):
        d.extract(0, range=(2.0, 1.0))
    with pytest.raises(volstream.Error, match="range"):
        d.extract(0, range="low")
    with pytest.raises(volstream.Error, match="mode"):
        d.play(0, 2, mode="fast")
    with pytest.raises(volstream.Error, match="step"):
        d.play(0, 9)
