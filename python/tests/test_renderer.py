"""volstream.Renderer: arrays and stores, against the CLI's image and statistics; the embedding
calls, zero-copy output, threads and bad scenes."""
import json
import threading

import numpy as np
import pytest

import volstream
from conftest import blobs

TF = [[0.2, 0.1, 0.2, 1.0, 0.0], [0.6, 0.2, 0.9, 0.4, 0.05], [1.0, 1.0, 0.3, 0.1, 0.3]]


def scene(data, **extra):
    s = {"data": data, "image": {"width": 48, "height": 40},
         "transfer_function": {"points": TF}}
    s.update(extra)
    return s


@pytest.fixture
def vol():
    return blobs((16, 24, 32))


def test_array_renders_as_the_store_built_from_it(tmp_path, vol):
    volstream.hybon.build(vol, tmp_path / "v.hybon", brick=16)
    mem = volstream.Renderer(scene(vol), brick=16)
    store = volstream.Renderer(scene(str(tmp_path / "v.hybon")))
    assert mem.dims == store.dims == (32, 24, 16)
    assert mem.levels == store.levels
    for level in (0, 1):
        mem.set_level(level)
        store.set_level(level)
        a, b = mem.render(), store.render()
        assert a.shape == (40, 48, 4) and a.dtype == np.float32
        assert a[..., 3].max() > 0.1, "the volume should be visible"
        if level == 0:
            np.testing.assert_array_equal(a, b)
        else:
            # The store keeps coarse sigma as 16-bit codes, the array source the exact sigma.
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-4)
        assert mem.stats["level"] == level


def test_against_the_cli_png_and_stats(tmp_path, vol, cli):
    plt = pytest.importorskip("matplotlib.image", reason="python3-matplotlib not installed")
    volstream.hybon.build(vol, tmp_path / "v.hybon", brick=8)
    s = scene("v.hybon", distribution="gaussian", level=1)
    (tmp_path / "scene.json").write_text(json.dumps(s))
    cli("render", tmp_path / "scene.json", "-o", tmp_path / "c.png", "--stats",
        tmp_path / "c.json")
    s["data"] = str(tmp_path / "v.hybon")
    r = volstream.Renderer(s)
    straight = r.render()
    png = plt.imread(tmp_path / "c.png")
    assert png.shape == straight.shape
    assert (png[..., 3] > 2 / 255).any()
    np.testing.assert_allclose(straight[..., 3], png[..., 3], atol=1.01 / 255)
    # 8-bit straight colour is coarse where alpha is small: compare premultiplied colour.
    np.testing.assert_allclose(straight[..., :3] * straight[..., 3:], png[..., :3] * png[..., 3:],
                               atol=2.01 / 255)
    bright = png[..., 3] > 0.25
    np.testing.assert_allclose(straight[bright], png[bright], atol=8.01 / 255)
    cli_stats = json.loads((tmp_path / "c.json").read_text())
    # The CLI measures its own process' peak resident set besides (process_peak_rss).
    assert set(r.stats) == set(cli_stats) - {"process_peak_rss"}
    for k in ("level", "bricks_total", "bricks_visited", "splats", "distribution"):
        assert r.stats[k] == cli_stats[k], k
    pre = r.render(premultiplied=True)
    np.testing.assert_allclose(pre[..., :3], straight[..., :3] * straight[..., 3:], atol=1e-5)


def test_render_into_out_without_a_copy(vol):
    r = volstream.Renderer(scene(vol))
    assert r.image_shape == (40, 48, 4)
    out = np.zeros((40, 48, 4), np.float32)
    got = r.render(out=out)
    assert got is out
    assert out[..., 3].max() > 0
    bad = [np.zeros((40, 48, 4), np.float64), np.zeros((48, 40, 4), np.float32),
           np.zeros((40, 48, 8), np.float32)[..., ::2], [[0.0]]]
    for o in bad:
        with pytest.raises(volstream.Error):
            r.render(out=o)
    ro = np.zeros((40, 48, 4), np.float32)
    ro.flags.writeable = False
    with pytest.raises(volstream.Error, match="read-only"):
        r.render(out=ro)


def test_camera_transfer_function_level_and_data_changed(vol):
    r = volstream.Renderer(scene(vol))
    first = r.render().copy()
    cam = r.camera
    assert set(cam) == {"eye", "center", "up", "fov"}
    assert r.stats["camera"]["eye"] == pytest.approx(cam["eye"])
    r.set_camera(eye=[cam["center"][0], cam["center"][1], cam["center"][2] + 80.0],
                 center=cam["center"], up=(0, 1, 0), fov=25)
    moved = r.render()
    assert not np.array_equal(moved, first)
    assert r.stats["camera"]["eye"][2] == pytest.approx(cam["center"][2] + 80.0)
    r.set_transfer_function(np.array([[0.0, 1, 1, 1, 0.0], [1.2, 1, 1, 1, 0.0]]))
    assert r.render()[..., 3].max() == 0
    r.set_transfer_function({"points": TF})
    r.set_level("auto", budget_ms=1000)
    r.set_level(r.levels - 1)
    assert r.render()[..., 3].max() >= 0 and r.stats["level"] == r.levels - 1
    r.set_level(0)
    before = r.render().copy()
    vol[...] = vol[::-1].copy()
    r.data_changed()
    after = r.render()
    fresh = volstream.Renderer(scene(vol))
    fresh.set_camera(**{k: v for k, v in r.camera.items()})
    np.testing.assert_array_equal(after, fresh.render())
    assert not np.array_equal(before, after)


def test_other_dtypes_are_converted_and_data_changed_reconverts():
    a = blobs((16, 16, 16), dtype=np.uint8)
    tf = [[0, 0.5, 0.5, 1, 0.0], [255, 1, 0.5, 0, 0.2]]
    r = volstream.Renderer(scene(a, transfer_function={"points": tf}, spacing=(1, 1, 2)))
    f = volstream.Renderer(scene(a.astype(np.float32), transfer_function={"points": tf},
                                 spacing=(1, 1, 2)))
    np.testing.assert_array_equal(r.render(), f.render())
    a[:8] = 0
    r.data_changed()
    f2 = volstream.Renderer(scene(a.astype(np.float32), transfer_function={"points": tf},
                                  spacing=(1, 1, 2)))
    np.testing.assert_array_equal(r.render(), f2.render())


def test_dtht_scene_set_time(tmp_path):
    steps = [blobs((8, 16, 16), seed=s) for s in range(3)]
    volstream.dtht.build(steps, tmp_path / "s.dtht", lam=0.0, brick=8)
    r = volstream.Renderer(scene({"dtht": str(tmp_path / "s.dtht"), "time": 0}))
    imgs = []
    for t in range(3):
        r.set_time(t)
        imgs.append(r.render().copy())
        assert r.stats["time"] == t
    assert not np.array_equal(imgs[0], imgs[2])
    r.set_range(0.0, 0.5)
    r.render()
    with pytest.raises(volstream.Error):
        r.set_time(7)
    with pytest.raises(volstream.Error):
        r.set_range(1.0, 0.0)


def test_two_renderers_in_two_threads(vol):
    views = [dict(eye=(16, 12, 120), center=(16, 12, 8), up=(0, 1, 0)),
             dict(eye=(120, 12, 8), center=(16, 12, 8))]
    refs = []
    for v in views:
        r = volstream.Renderer(scene(vol))
        r.set_camera(**v)
        refs.append(r.render().copy())
    results = [None, None]
    errors = []

    def work(i):
        try:
            r = volstream.Renderer(scene(vol))
            r.set_camera(**views[i])
            for _ in range(3):
                results[i] = r.render().copy()
        except Exception as e:  # reported below
            errors.append(e)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    for i in range(2):
        np.testing.assert_array_equal(results[i], refs[i])


def test_memory_budget_argument_is_the_scene_key(vol):
    img = volstream.Renderer(scene(vol)).render()
    for budget, want in ((3 << 20, 3 << 20), ("2M", 2 << 20)):
        r = volstream.Renderer(scene(vol), memory_budget=budget)
        # The budget changes what is kept, not what is drawn.
        np.testing.assert_array_equal(r.render(), img)
        assert r.stats["memory"]["budget"] == want
        assert r.stats["memory"]["total"] <= want
    with pytest.raises(volstream.Error, match="both"):
        volstream.Renderer(scene(vol, memory_budget="4M"), memory_budget="2M")
    for bad in ("lots", -1, 0):
        with pytest.raises(volstream.Error, match="memory_budget"):
            volstream.Renderer(scene(vol), memory_budget=bad)


def test_prefetch_view_reads_the_next_views_bricks(tmp_path, vol):
    """prefetch_view(next camera) reads that view's bricks between frames; the frame drawn
    there afterwards is the same image, and the current camera is left as it was."""
    volstream.hybon.build(vol, tmp_path / "v.hybon", brick=8)
    r = volstream.Renderer(scene(str(tmp_path / "v.hybon")))
    r.render()
    cam = r.camera
    eye = np.array(cam["eye"]) + np.array([20.0, 0.0, 0.0])
    first = r.prefetch_view(eye=list(eye))
    assert set(first) == {"level", "bricks", "resident", "requested", "refused", "bytes", "ms"}
    assert first["bricks"] > 0 and first["resident"] + first["requested"] <= first["bricks"]
    assert r.camera == cam
    for _ in range(400):
        if r.prefetch_view(eye=list(eye))["resident"] == first["bricks"]:
            break
        threading.Event().wait(0.005)
    assert r.prefetch_view(eye=list(eye))["resident"] == first["bricks"]
    r.set_camera(eye=list(eye))
    ahead = r.render().copy()
    fresh = volstream.Renderer(scene(str(tmp_path / "v.hybon")))
    fresh.set_camera(**{k: v for k, v in r.camera.items()})
    np.testing.assert_array_equal(fresh.render(), ahead)
    with pytest.raises(volstream.Error, match="max_bytes"):
        r.prefetch_view(max_bytes=-1)
    with pytest.raises(volstream.Error, match="differ"):
        r.prefetch_view(eye=cam["center"], center=cam["center"])


def test_method_key_draws_with_either_method(vol):
    """The scene's "method": the ray marcher's image against splatting's (the default camera is
    a perspective view, where the two sample different sheets: docs/SCENE.md states an RMSE of
    the premultiplied pixels <= 0.01 at level 0), and the stats say which drew each frame."""
    splat = volstream.Renderer(scene(vol))
    march = volstream.Renderer(scene(vol, method="raymarch"))
    a, b = splat.render(premultiplied=True), march.render(premultiplied=True)
    assert splat.stats["method"] == "splat" and march.stats["method"] == "raymarch"
    assert march.stats["method_choice"] == "scene"
    assert b[..., 3].max() > 0.1
    assert float(np.sqrt(np.mean((a - b) ** 2))) <= 0.01
    auto = volstream.Renderer(scene(vol, method="auto"))
    auto.render()
    assert auto.stats["method_choice"] == "auto: measuring"
    with pytest.raises(volstream.Error, match="method"):
        volstream.Renderer(scene(vol, method="fast"))


def test_bad_scenes_raise_error(tmp_path, vol):
    bad = [
        "not a dict",
        {"transfer_function": {"points": TF}},
        scene(vol, colour="red"),
        scene(vol, transfer_function={"points": []}),
        scene(vol, transfer_function={"points": [[0, 2, 0, 0, 0]]}),
        scene(vol, image={"width": -4, "height": 4}),
        scene(vol, camera={"eye": [0, 0, 1]}),
        scene(vol[0]),
        scene(vol[:, ::2]),
        scene(vol.astype(np.complex64)),
        scene(str(tmp_path / "missing.hybon")),
        scene(vol, spacing=(1, -1, 1)),
        scene(str(tmp_path / "x.hybon"), spacing=(1, 1, 1)),
        scene(vol, image={"width": object(), "height": 4}),
    ]
    for s in bad:
        with pytest.raises(volstream.Error):
            volstream.Renderer(s)
    for brick in (12, -1):
        with pytest.raises(volstream.Error):
            volstream.Renderer(scene(vol), brick=brick)
    with pytest.raises(volstream.Error):
        volstream.Renderer(scene(vol), filter="median")
    r = volstream.Renderer(scene(vol))
    with pytest.raises(volstream.Error):
        r.set_level(r.levels)
    with pytest.raises(volstream.Error):
        r.set_level(-1)
    with pytest.raises(volstream.Error):
        r.set_level("fine")
    with pytest.raises(volstream.Error):
        r.set_time(1)
    with pytest.raises(volstream.Error):
        r.set_camera(fov=200)
    with pytest.raises(volstream.Error):
        r.set_camera(eye=(1, 2), center=(0, 0, 0))
    with pytest.raises(volstream.Error):
        r.set_camera(eye=(0, 0, 0), center=(0, 0, 0))
    with pytest.raises(volstream.Error):
        r.set_transfer_function([[0, 1, 1]])
    volstream.hybon.build(vol, tmp_path / "v.hybon", brick=8)
    store = volstream.Renderer(scene(str(tmp_path / "v.hybon")))
    with pytest.raises(volstream.Error, match="store"):
        store.data_changed()
