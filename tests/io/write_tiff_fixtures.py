# Writes TIFF-stack fixtures with tifffile (and PNG slices with Pillow) for tiff_stack_test.cpp:
# each volume's truth as raw little-endian samples, listed in manifest.txt as
#   NAME TRUTH TYPE X Y Z
# Exit 3: tifffile not importable. PNG slices and LZW files (written by Pillow's libtiff) are
# skipped (no manifest line) without Pillow.
import os
import sys

try:
    import numpy as np
    import tifffile
except ImportError:
    sys.exit(3)

out = sys.argv[1]
rng = np.random.default_rng(int(sys.argv[2]))
manifest = []


def truth(name, a, z_first):
    path = os.path.join(out, name + ".truth")
    a.astype(a.dtype.newbyteorder("<")).tofile(path)
    z, y, x = a.shape
    manifest.append(f"{name} {name}.truth {a.dtype.name} {x} {y} {z}")


def rand(dtype, shape):
    if np.dtype(dtype).kind == "f":
        return rng.standard_normal(shape).astype(dtype) * 100
    info = np.iinfo(dtype)
    return rng.integers(info.min, info.max, size=shape, endpoint=True, dtype=dtype)


# Multi-page files: one page per z, shapes odd so x and y cannot be swapped unnoticed.
for name, dtype, shape, kw in [
    ("u8.tif", np.uint8, (5, 7, 11), {}),
    ("u16.tiff", np.uint16, (4, 9, 6), {}),
    ("f32.tif", np.float32, (3, 5, 8), {}),
    ("i16_zlib.tif", np.int16, (6, 4, 5), {"compression": "zlib"}),
    ("be_u16.tif", np.uint16, (4, 6, 7), {"byteorder": ">"}),
    # Layouts the reader decodes itself: predictor, strips of a few rows, big-endian deflate.
    ("u16_predictor.tif", np.uint16, (5, 13, 9), {"compression": "zlib", "predictor": True}),
    ("be_i32_predictor.tif", np.int32, (3, 7, 10),
     {"compression": "zlib", "predictor": True, "byteorder": ">"}),
    ("f64_strips.tif", np.float64, (4, 11, 6), {"rowsperstrip": 3}),
    ("i8_zlib_strips.tif", np.int8, (3, 10, 5), {"compression": "zlib", "rowsperstrip": 4}),
    ("u64.tif", np.uint64, (2, 3, 4), {}),
    # And one left to OpenImageIO: tiles.
    ("u16_tiled.tif", np.uint16, (3, 32, 48), {"tile": (16, 16)}),
]:
    a = rand(dtype, shape)
    tifffile.imwrite(os.path.join(out, name), a, photometric="minisblack", **kw)
    truth(name, a, True)

# A folder of 2D TIFF slices named so that lexical order differs from natural order.
a = rand(np.uint16, (12, 5, 6))
os.makedirs(os.path.join(out, "slices_tif"))
for z in range(a.shape[0]):
    tifffile.imwrite(os.path.join(out, "slices_tif", f"slice{z}.tif"), a[z],
                     photometric="minisblack")
truth("slices_tif", a, True)

# A folder whose third slice has another width.
os.makedirs(os.path.join(out, "odd_size"))
for z, w in enumerate([6, 6, 7, 6]):
    tifffile.imwrite(os.path.join(out, "odd_size", f"s{z}.tif"),
                     rand(np.uint8, (5, w)), photometric="minisblack")

# A folder of multi-page TIFFs stays a series of volumes.
os.makedirs(os.path.join(out, "series_tif"))
for t in range(2):
    tifffile.imwrite(os.path.join(out, "series_tif", f"t{t}.tif"), rand(np.uint8, (3, 4, 5)),
                     photometric="minisblack")

tifffile.imwrite(os.path.join(out, "rgb.tif"), rand(np.uint8, (4, 5, 3)), photometric="rgb")

try:
    from PIL import Image

    a = rand(np.uint8, (10, 6, 9))
    os.makedirs(os.path.join(out, "slices_png"))
    for z in range(a.shape[0]):
        Image.fromarray(a[z], mode="L").save(os.path.join(out, "slices_png", f"img_{z}.png"))
    truth("slices_png", a, True)

    # LZW, written by libtiff under Pillow: random bytes (the code table fills and is cleared)
    # and smooth 16-bit pages (long strings).
    z, y, x = np.mgrid[0:4, 0:60, 0:70]
    for name, a in [("lzw_u8.tif", rand(np.uint8, (3, 150, 200))),
                    ("lzw_u16.tif", ((x * 37 + y * 11 + z * 5) % 4000).astype(np.uint16))]:
        pages = [Image.fromarray(p) for p in a]
        pages[0].save(os.path.join(out, name), compression="tiff_lzw", save_all=True,
                      append_images=pages[1:])
        truth(name, a, True)
except ImportError:
    pass

with open(os.path.join(out, "manifest.txt"), "w") as f:
    f.write("\n".join(manifest) + "\n")
