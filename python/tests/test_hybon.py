"""volstream.hybon: builds from arrays and files, levels against numpy and the CLI, cancellation."""
import os
import signal

import numpy as np
import pytest

import volstream
from conftest import blobs, no_files, write_nrrd

SUMMARY_KEYS = {"path", "levels", "bricks", "payload_bricks", "uniform_leaves",
                "background_leaves", "store_bytes", "input_voxels", "non_finite_samples",
                "background_samples", "planned_memory", "compacted", "value_range", "seconds",
                "voxels_per_second"}


def blocks(a):
    """(z, y, x) -> the 2x2x2 blocks as the last axis (even dims)."""
    z, y, x = a.shape
    return a.reshape(z // 2, 2, y // 2, 2, x // 2, 2).transpose(0, 2, 4, 1, 3, 5).reshape(
        z // 2, y // 2, x // 2, 8)


def test_box_levels_are_block_means_and_stds(tmp_path, volume):
    s = volstream.hybon.build(volume, tmp_path / "v.hybon", brick=8)
    assert set(s) >= SUMMARY_KEYS
    assert s["input_voxels"] == volume.size
    assert s["value_range"] == pytest.approx((volume.min(), volume.max()))
    h = volstream.hybon.open(tmp_path / "v.hybon")
    assert h.levels == s["levels"] and h.dims == (32, 24, 16) and h.brick == 8
    assert h.level_dims(1) == (16, 12, 8)
    assert h.level_dims(h.levels - 1) == (1, 1, 1)
    assert h.value_range == pytest.approx(s["value_range"])
    mu0, sigma0 = h.level(0)
    assert mu0.dtype == np.float32 and mu0.shape == volume.shape
    np.testing.assert_array_equal(mu0, volume)
    np.testing.assert_array_equal(sigma0, 0)
    mu1, sigma1 = h.level(1)
    b = blocks(volume.astype(np.float64))
    np.testing.assert_allclose(mu1, b.mean(-1), rtol=0, atol=1e-6)
    # Coarse sigma is stored in a narrower type (DESIGN §3): a few parts in a thousand.
    np.testing.assert_allclose(sigma1, b.std(-1), rtol=5e-3, atol=1e-4)
    mu2, _ = h.level(2)
    np.testing.assert_allclose(mu2, blocks(b.mean(-1)).mean(-1), rtol=0, atol=1e-6)


@pytest.mark.parametrize("dtype", [np.uint8, np.int8, np.uint16, np.int16, np.uint32, np.int32,
                                   np.uint64, np.int64, np.float32, np.float64])
def test_every_sample_type_builds_the_float32_samples(tmp_path, dtype):
    a = blobs((8, 8, 8), dtype=dtype)
    volstream.hybon.build(a, tmp_path / "t.hybon", brick=8)
    store = volstream.hybon.open(tmp_path / "t.hybon")
    mu0, _ = store.level(0)
    np.testing.assert_array_equal(mu0, a.astype(np.float32))
    # Every type keeps its own samples at level 0, bit for bit.
    assert store.level0_type == np.dtype(dtype).name
    native = store.native_level0()
    assert native.dtype == np.dtype(dtype)
    np.testing.assert_array_equal(native, a)


@pytest.mark.parametrize("dtype", [np.uint32, np.int64, np.uint64, np.float64])
def test_wide_types_keep_values_float32_cannot_hold(tmp_path, dtype):
    # Integers past 2^24 and doubles finer than float32: a float32 level 0 would round them.
    a = blobs((9, 10, 11), dtype=np.float64)
    if np.dtype(dtype).kind == "f":
        a = a + 1e-12 * np.arange(a.size).reshape(a.shape)
    else:
        a = (a * 1e3).astype(dtype) + dtype(2**31 + 1)
    a = a.astype(dtype)
    assert not np.array_equal(a.astype(np.float32).astype(dtype), a)
    volstream.hybon.build(a, tmp_path / "w.hybon", brick=8, codec="zstd")
    store = volstream.hybon.open(tmp_path / "w.hybon")
    np.testing.assert_array_equal(store.native_level0(), a)
    mu0, _ = store.level(0)
    np.testing.assert_array_equal(mu0, a.astype(np.float32))
    # zfp codes float32: level 0 stays float32 there, and its bricks have no native samples.
    small = (blobs((9, 10, 11), dtype=np.float64) * 100).astype(dtype)
    volstream.hybon.build(small, tmp_path / "z.hybon", brick=8, codec="zfp", tolerance=0.5)
    z = volstream.hybon.open(tmp_path / "z.hybon")
    assert z.level0_type == "float32"


def test_file_source_equals_array_source_and_the_cli(tmp_path, volume, cli):
    src = write_nrrd(tmp_path / "v.nrrd", volume, spacing=(0.5, 1.0, 2.0))
    volstream.hybon.build(src, tmp_path / "f.hybon", brick=8, codec="zstd")
    volstream.hybon.build(volume, tmp_path / "a.hybon", brick=8, spacing=(0.5, 1.0, 2.0))
    f = volstream.hybon.open(str(tmp_path / "f.hybon"))
    a = volstream.hybon.open(str(tmp_path / "a.hybon"))
    assert f.spacing == a.spacing == (0.5, 1.0, 2.0)
    assert f.codec == "zstd" and a.codec == "blosc-zstd"  # None: the CLI's default
    cli("hybon", "build", src, "-o", tmp_path / "c.hybon", "--brick", 8)
    for level in range(f.levels):
        fm, fs = f.level(level)
        am, as_ = a.level(level)
        np.testing.assert_array_equal(fm, am)
        np.testing.assert_array_equal(fs, as_)
        cli("hybon", "extract", tmp_path / "c.hybon", "--level", level, "-o", tmp_path / "x")
        np.testing.assert_array_equal(volstream.open(tmp_path / "x_mu.nrrd").read(), fm)
        np.testing.assert_array_equal(volstream.open(tmp_path / "x_sigma.nrrd").read(), fs)


def test_background_is_nan(tmp_path):
    a = blobs((8, 8, 8))
    a[:4] = -1.0
    volstream.hybon.build(a, tmp_path / "b.hybon", brick=8, background=-1.0)
    mu, sigma = volstream.hybon.open(tmp_path / "b.hybon").level(0)
    assert np.isnan(mu[:4]).all() and np.isnan(sigma[:4]).all()
    np.testing.assert_array_equal(mu[4:], a[4:])


def test_progress_reports_fractions_and_false_cancels(tmp_path, volume):
    seen = []
    volstream.hybon.build(volume, tmp_path / "ok.hybon", brick=8, progress=seen.append)
    assert seen and seen[-1] == pytest.approx(1.0) and all(0 <= f <= 1 for f in seen)
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(volstream.Cancelled):
        volstream.hybon.build(volume, out / "c.hybon", brick=8, progress=lambda f: False)
    assert no_files(out)
    # Cancelled after the last slab, when the store is already complete: removed as well.
    with pytest.raises(volstream.Cancelled):
        volstream.hybon.build(volume, out / "d.hybon", brick=8, progress=lambda f: f < 1.0)
    assert no_files(out)


def test_an_exception_in_progress_propagates_and_cleans_up(tmp_path, volume):
    def boom(f):
        raise ValueError("from the callback")

    with pytest.raises(ValueError, match="from the callback"):
        volstream.hybon.build(volume, tmp_path / "e.hybon", brick=8, progress=boom)
    assert no_files(tmp_path)


def test_ctrl_c_cancels_the_build(tmp_path, volume):
    def interrupt(f):
        os.kill(os.getpid(), signal.SIGINT)
        return True

    with pytest.raises(KeyboardInterrupt):
        volstream.hybon.build(volume, tmp_path / "i.hybon", brick=8, progress=interrupt)
    assert no_files(tmp_path)


def test_zfp_tolerance_bounds_every_level(tmp_path, volume):
    volstream.hybon.build(volume, tmp_path / "x.hybon", brick=8, codec="none")
    exact = volstream.hybon.open(tmp_path / "x.hybon")
    assert exact.tolerance is None
    lo, hi = float(volume.min()), float(volume.max())
    path = tmp_path / "v.nrrd"
    write_nrrd(path, volume)
    # "N%" of the range from an array and from a file (which is read twice), and data units.
    for source, tol, bound in ((volume, "1%", 0.01 * (hi - lo)), (path, "0.5%", 0.005 * (hi - lo)),
                               (volume, 1e-3, 1e-3)):
        out = tmp_path / "z.hybon"
        volstream.hybon.build(source, out, brick=8, codec="zfp", tolerance=tol)
        h = volstream.hybon.open(out)
        assert h.codec == "zfp" and h.tolerance == pytest.approx(bound, rel=1e-6)
        for level in range(h.levels):
            for got, want in zip(h.level(level), exact.level(level)):
                assert np.array_equal(np.isnan(got), np.isnan(want))
                assert np.nanmax(np.abs(got.astype(np.float64) - want)) <= bound
        os.remove(out)


def test_tolerance_errors_name_the_problem(tmp_path, volume):
    out = tmp_path / "t.hybon"
    cases = [(dict(codec="zfp"), "needs tolerance"),
             (dict(codec="blosc-zstd", tolerance="1%"), "lossless"),
             (dict(tolerance="1%"), "lossless"),
             (dict(codec="zfp", tolerance=-1.0), "tolerance"),
             (dict(codec="zfp", tolerance=float("nan")), "tolerance"),
             (dict(codec="zfp", tolerance="150%"), "tolerance"),
             (dict(codec="zfp", tolerance="tiny"), "tolerance")]
    for kwargs, what in cases:
        with pytest.raises(volstream.Error, match=what):
            volstream.hybon.build(volume, out, brick=8, **kwargs)
    assert no_files(tmp_path)


def test_sigint_from_outside_interrupts_a_running_build(tmp_path):
    """Ctrl-C as a terminal sends it: SIGINT from another process while the C++ build runs
    (GIL released, no progress callback of the caller's)."""
    import subprocess
    import sys
    import time
    # The child compiles its kernels in a small build first (a signal inside PoCL's compiler
    # fails that build as an error instead), says it is about to build, and builds without a
    # progress callback: half a second later it is inside the C++ build with the GIL released,
    # where only the engine's own check of Python's signal flag can stop it.
    script = (
        "import sys, numpy as np, volstream\n"
        "a = np.random.default_rng(1).random((768, 256, 256), dtype=np.float32)\n"
        "volstream.hybon.build(a[:16, :16, :16].copy(), sys.argv[2], brick=8,\n"
        "                      codec='zstd')  # every kernel compiled before the signal can come\n"
        "print('building', flush=True)\n"
        "try:\n"
        "    volstream.hybon.build(a, sys.argv[1], brick=8, codec='zstd')\n"
        "except volstream.Interrupted as e:\n"
        "    print('interrupted:', e, flush=True)\n"
        "    sys.exit(3)\n"
        "print('finished', flush=True)\n")
    (tmp_path / "out").mkdir()
    out = tmp_path / "out" / "big.hybon"
    p = subprocess.Popen([sys.executable, "-c", script, str(out), str(tmp_path / "warm.hybon")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env=os.environ.copy())
    assert p.stdout.readline().strip() == "building"
    time.sleep(0.5)
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=120)
    if "finished" in stdout:
        pytest.skip("the build finished before SIGINT arrived (a very fast machine)")
    assert p.returncode == 3, stdout + stderr
    assert "interrupted" in stdout and "Ctrl-C" in stdout
    assert no_files(out.parent)


def test_bad_input_raises_error(tmp_path, volume):
    out = tmp_path / "x.hybon"
    bad = [
        (volume[0], "2D"),
        (volume[:, :, ::2], "C-contiguous"),
        (volume.astype(np.complex64), "complex64"),
        (volume > 0.5, "bool"),
        (volume.astype(np.float16), "float16"),
        (volume.astype(">f4"), "byte order"),
        (np.zeros((0, 4, 4), np.float32), "empty"),
        ("nonsense", "nonsense"),
    ]
    for source, what in bad:
        with pytest.raises(volstream.Error, match=what):
            volstream.hybon.build(source, out)
    with pytest.raises(volstream.Error):
        volstream.hybon.build(object(), out)
    for brick in (12, -8, 0):
        with pytest.raises(volstream.Error, match="brick"):
            volstream.hybon.build(volume, out, brick=brick)
    with pytest.raises(volstream.Error, match="progress"):
        volstream.hybon.build(volume, out, progress=5)
    with pytest.raises(volstream.Error, match="memory_budget"):
        volstream.hybon.build(volume, out, memory_budget=-1)
    with pytest.raises(volstream.Error):
        volstream.hybon.build(volume, out, filter="median")
    with pytest.raises(volstream.Error):
        volstream.hybon.build(volume, out, codec="zip")
    with pytest.raises(volstream.Error, match="spacing"):
        volstream.hybon.build(volume, out, spacing=(1, 0, 1))
    with pytest.raises(volstream.Error, match="spacing"):
        volstream.hybon.build(volume, out, spacing=(1, 1))
    with pytest.raises(volstream.Error):
        volstream.hybon.build(volume, tmp_path / "no" / "such" / "dir.hybon")
    assert not out.exists()
    with pytest.raises(volstream.Error, match="missing.hybon"):
        volstream.hybon.open(tmp_path / "missing.hybon")
    (tmp_path / "junk.hybon").write_bytes(b"\0" * 1000)
    with pytest.raises(volstream.Error, match="junk.hybon"):
        volstream.hybon.open(tmp_path / "junk.hybon")
    volstream.hybon.build(volume, out, brick=8)
    h = volstream.hybon.open(out)
    with pytest.raises(volstream.Error, match="level"):
        h.level(h.levels)
    with pytest.raises(volstream.Error):
        h.level_dims(-1)
    data = out.read_bytes()
    out.write_bytes(data[: len(data) // 2])
    with pytest.raises(volstream.Error):
        volstream.hybon.open(out).level(0)



def test_builds_in_two_threads(tmp_path):
    import threading

    arrays = [blobs((8, 16, 16), seed=s) for s in range(2)]
    errors = []

    def work(i):
        try:
            volstream.hybon.build(arrays[i], tmp_path / f"t{i}.hybon", brick=8)
        except Exception as e:  # reported below
            errors.append(e)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    for i in range(2):
        mu, _ = volstream.hybon.open(tmp_path / f"t{i}.hybon").level(0)
        np.testing.assert_array_equal(mu, arrays[i])
