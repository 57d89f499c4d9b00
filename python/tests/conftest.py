"""Shared fixtures of the Python tests: the CLI (when built), small volumes and file writers."""
import os
import subprocess

import numpy as np
import pytest

import volstream


@pytest.fixture
def cli():
    """Runs the volstream CLI (ctest passes its path); skips visibly when it is not built."""
    exe = os.environ.get("VOLSTREAM_CLI")
    if not exe or not os.path.exists(exe):
        pytest.skip("volstream CLI not built (VOLSTREAM_CLI unset): CLI comparison skipped")

    def run(*args):
        r = subprocess.run([exe, *map(str, args)], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        return r.stdout

    return run


def blobs(shape=(16, 24, 32), seed=0, dtype=np.float32):
    """Smooth random field (z, y, x) plus noise: structure at every level, never all zeros."""
    rng = np.random.default_rng(seed)
    z, y, x = np.meshgrid(*[np.linspace(0, 1, n) for n in shape], indexing="ij")
    f = np.exp(-((x - 0.4) ** 2 + (y - 0.5) ** 2 + (z - 0.5) ** 2) / 0.05)
    f += 0.1 * rng.random(shape)
    if np.issubdtype(dtype, np.integer):
        f = f * 200
    return np.ascontiguousarray(f.astype(dtype))


def write_nrrd(path, arr, spacing=(1.0, 1.0, 1.0)):
    """A raw little-endian NRRD of `arr` (z, y, x), written by hand."""
    types = {np.uint8: "uint8", np.int16: "int16", np.uint16: "uint16", np.float32: "float",
             np.float64: "double", np.int32: "int32"}
    t = types[arr.dtype.type]
    header = (
        "NRRD0004\n"
        f"type: {t}\n"
        "dimension: 3\n"
        f"sizes: {arr.shape[2]} {arr.shape[1]} {arr.shape[0]}\n"
        f"spacings: {spacing[0]} {spacing[1]} {spacing[2]}\n"
        "endian: little\n"
        "encoding: raw\n\n"
    )
    with open(path, "wb") as f:
        f.write(header.encode())
        f.write(np.ascontiguousarray(arr).astype(arr.dtype.newbyteorder("<")).tobytes())
    return str(path)


def no_files(folder):
    return sorted(os.listdir(folder)) == []


@pytest.fixture
def volume():
    return blobs()


__all__ = ["volstream", "blobs", "write_nrrd", "no_files"]
