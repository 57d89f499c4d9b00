"""Reading and writing the raw float32 NRRDs (attached header) that `volstream hybon extract`
writes, for the Python bench scripts (Debian's numpy; no NRRD library needed)."""
import numpy as np


def read_header(path):
    """(fields, data offset, file bytes) of an attached-header NRRD."""
    blob = open(path, "rb").read()
    end = blob.index(b"\n\n") + 2
    fields = {}
    for line in blob[:end].decode().splitlines()[1:]:
        if ":" in line and not line.startswith("#"):
            k, v = line.split(":", 1)
            fields[k.strip()] = v.strip().lstrip("=").strip()
    if fields.get("type") not in ("float", "float32") or fields.get("encoding") != "raw":
        raise SystemExit(path + ": expected a raw float32 NRRD")
    return fields, end, blob


def read(path):
    """The samples as a numpy array, axes reversed (z, y, x; histogram bins last)."""
    fields, end, blob = read_header(path)
    sizes = [int(x) for x in fields["sizes"].split()]
    data = np.frombuffer(blob, dtype="<f4", offset=end, count=int(np.prod(sizes)))
    return data.reshape(sizes[::-1])


def write(path, vol):
    z, y, x = vol.shape
    with open(path, "wb") as f:
        f.write(("NRRD0004\ntype: float\ndimension: 3\nsizes: %d %d %d\nendian: little\n"
                 "encoding: raw\n\n" % (x, y, z)).encode())
        f.write(np.ascontiguousarray(vol, dtype="<f4").tobytes())
