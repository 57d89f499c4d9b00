"""volstream.open: NRRD, NIfTI (against nibabel), raw and series; the errors of bad input."""
import os

import numpy as np
import pytest

import volstream
from conftest import blobs, write_nrrd


def test_import_sets_pocl_affinity():
    assert os.environ.get("POCL_AFFINITY") is not None
    assert issubclass(volstream.Cancelled, volstream.Error)
    assert issubclass(volstream.Interrupted, volstream.Cancelled)
    assert issubclass(volstream.Interrupted, KeyboardInterrupt)
    for f in (volstream.open, volstream.Volume.read, volstream.hybon.build, volstream.hybon.open,
              volstream.dtht.build, volstream.dtht.open, volstream.Renderer.render,
              volstream.Renderer.set_camera, volstream.dtht.Store.play):
        assert f.__doc__ and len(f.__doc__) > 40


@pytest.mark.parametrize("dtype", [np.uint8, np.int16, np.uint16, np.float32, np.float64])
def test_nrrd_reads_in_file_type(tmp_path, dtype):
    a = blobs((5, 6, 7), dtype=dtype)
    v = volstream.open(write_nrrd(tmp_path / "a.nrrd", a, spacing=(0.5, 1.0, 2.0)))
    assert v.dims == (7, 6, 5)
    assert v.dtype == np.dtype(dtype)
    assert v.spacing == (0.5, 1.0, 2.0)
    assert v.steps == 1
    r = v.read()
    assert r.shape == (5, 6, 7) and r.dtype == np.dtype(dtype)
    np.testing.assert_array_equal(r, a)


def test_nifti_against_nibabel(tmp_path):
    nib = pytest.importorskip("nibabel", reason="python3-nibabel not installed")
    a = blobs((6, 7, 8), dtype=np.int16)
    # nibabel's arrays are (x, y, z): the transpose of ours.
    img = nib.Nifti1Image(a.T.copy(), np.diag([0.5, 0.75, 1.25, 1.0]))
    nib.save(img, tmp_path / "a.nii.gz")
    v = volstream.open(tmp_path / "a.nii.gz")
    assert v.dims == (8, 7, 6)
    assert v.spacing == pytest.approx((0.5, 0.75, 1.25))
    ref = np.asarray(nib.load(tmp_path / "a.nii.gz").dataobj).T
    np.testing.assert_array_equal(v.read(), ref)


def test_scaled_nifti_reads_float32_as_nibabel_scales(tmp_path):
    nib = pytest.importorskip("nibabel", reason="python3-nibabel not installed")
    a = blobs((4, 5, 6), dtype=np.int16)
    img = nib.Nifti1Image(a.T.copy(), np.eye(4))
    img.header.set_slope_inter(0.5, -3.0)
    nib.save(img, tmp_path / "s.nii")
    v = volstream.open(tmp_path / "s.nii")
    assert v.dtype == np.float32 and v.file_dtype == np.int16
    assert v.scale == (0.5, -3.0)
    ref = nib.load(tmp_path / "s.nii").get_fdata().T
    np.testing.assert_allclose(v.read(), ref, rtol=0, atol=1e-4)


def test_4d_nifti_steps(tmp_path):
    nib = pytest.importorskip("nibabel", reason="python3-nibabel not installed")
    a = np.stack([blobs((3, 4, 5), seed=s) for s in range(3)])  # (t, z, y, x)
    nib.save(nib.Nifti1Image(a.transpose(3, 2, 1, 0).copy(), np.eye(4)), tmp_path / "t.nii")
    v = volstream.open(tmp_path / "t.nii")
    assert v.steps == 3
    for t in range(3):
        np.testing.assert_array_equal(v.read(t), a[t])
    with pytest.raises(volstream.Error, match="step 3"):
        v.read(3)


def test_raw_needs_dims_and_type(tmp_path):
    a = blobs((3, 4, 5), dtype=np.uint16)
    p = tmp_path / "a.raw"
    p.write_bytes(b"\0" * 16 + a.astype(">u2").tobytes())
    v = volstream.open(p, dims=(5, 4, 3), dtype="uint16", endian="big", offset=16)
    np.testing.assert_array_equal(v.read(), a)
    with pytest.raises(volstream.Error):
        volstream.open(p, dims=(5, 4, 3))
    with pytest.raises(volstream.Error):
        volstream.open(p, dims=(5, 4), dtype="uint16")
    with pytest.raises(volstream.Error):
        volstream.open(p, dims=(5, 4, 3), dtype="complex64")
    with pytest.raises(volstream.Error):
        volstream.open(p, dims=(50, 40, 30), dtype="uint16").read()


def test_bad_files_raise_error_naming_the_file(tmp_path):
    with pytest.raises(volstream.Error, match="missing.nrrd"):
        volstream.open(tmp_path / "missing.nrrd")
    a = blobs((4, 4, 4))
    p = write_nrrd(tmp_path / "t.nrrd", a)
    data = open(p, "rb").read()
    open(p, "wb").write(data[: len(data) - 100])  # truncated payload
    with pytest.raises(volstream.Error, match="t.nrrd"):
        volstream.open(p).read()
    h = tmp_path / "hostile.nrrd"
    h.write_bytes(b"NRRD0004\ntype: float\ndimension: 3\nsizes: 100000 100000 100000\n"
                  b"endian: little\nencoding: raw\n\n")
    with pytest.raises(volstream.Error):
        volstream.open(h).read()
    with pytest.raises(volstream.Error):
        volstream.open(12)


def test_vti_array_picks_the_point_data_array(tmp_path):
    vtk = pytest.importorskip("vtkmodules.all", reason="python3-vtk9 not installed")
    from vtkmodules.util import numpy_support

    a, b = blobs((3, 4, 5), seed=1), blobs((3, 4, 5), seed=2) * 10
    img = vtk.vtkImageData()
    img.SetDimensions(5, 4, 3)
    img.SetSpacing(0.5, 1.0, 1.5)
    for name, arr in (("first", a), ("second", b)):
        v = numpy_support.numpy_to_vtk(arr.ravel(), deep=True)
        v.SetName(name)
        img.GetPointData().AddArray(v)
    w = vtk.vtkXMLImageDataWriter()
    w.SetFileName(str(tmp_path / "two.vti"))
    w.SetInputData(img)
    assert w.Write() == 1
    np.testing.assert_array_equal(volstream.open(tmp_path / "two.vti", array="second").read(), b)
    v = volstream.open(tmp_path / "two.vti", array="first")
    assert v.spacing == (0.5, 1.0, 1.5)
    np.testing.assert_array_equal(v.read(), a)
    with pytest.raises(volstream.Error, match="third"):
        volstream.open(tmp_path / "two.vti", array="third").read()


def test_hdf5_array_and_time_axis(tmp_path):
    h5py = pytest.importorskip("h5py", reason="Debian's python3-h5py writes the fixture")
    rng = np.random.default_rng(3)
    a = rng.random((3, 4, 5, 6), dtype=np.float32)  # (t, z, y, x)
    b = rng.integers(0, 100, (4, 5, 6), dtype=np.int16)
    p = tmp_path / "f.h5"
    with h5py.File(p, "w") as f:
        f.create_dataset("series", data=a, chunks=(1, 2, 5, 6), compression="gzip")
        f.create_dataset("g/volume", data=b)
    with pytest.raises(volstream.Error, match="array"):
        volstream.open(p)  # two candidates: the error lists them
    v = volstream.open(p, array="series")
    assert v.steps == 3 and v.dims == (6, 5, 4)
    np.testing.assert_array_equal(v.read(step=2), a[2])
    w = volstream.open(p, array="g/volume")
    assert w.steps == 1 and w.dtype == np.int16
    np.testing.assert_array_equal(w.read(), b)
    # No time axis: the 4D array is not a series, and a 4D volume is refused by name.
    with pytest.raises(volstream.Error):
        volstream.open(p, array="series", time_axis="none").read()
