#!/usr/bin/env bash
# Builds the fuzz seed corpora from real files: small pieces of ../shared/data (headers with some
# data, small real files) and stores built by the volstream tool on a small generated series.
# Usage: tests/fuzz/make_corpus.sh [CORPUS_DIR] — default $VOLSTREAM_FUZZ_CORPUS or
# /tmp/volstream-fuzz-corpus; one subdirectory per target. The corpus lives outside the repo
# (never commit data copies). Env: VOLSTREAM_CLI (the volstream binary), VOLSTREAM_DATA_DIR.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
out="${1:-${VOLSTREAM_FUZZ_CORPUS:-/tmp/volstream-fuzz-corpus}}"
data="${VOLSTREAM_DATA_DIR:-$root/../shared/data}"
cli="${VOLSTREAM_CLI:-}"
if [[ -z "$cli" ]]; then
  for c in "$root"/build*/apps/volstream; do [[ -x "$c" ]] && cli="$c" && break; done
fi
[[ -d "$data" ]] || { echo "make_corpus: no data dir $data (set VOLSTREAM_DATA_DIR)" >&2; exit 1; }
mkdir -p "$out"/{fuzz_nrrd,fuzz_nifti,fuzz_vti,fuzz_raw,fuzz_metaimage,fuzz_legacy_vtk,fuzz_slc,fuzz_bov}
mkdir -p "$out"/{fuzz_hybon,fuzz_dtht,fuzz_scene,fuzz_zarr}
scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT

# Volume readers: real headers with a little data, re-sized copies, other encodings.
python3 - "$data" "$out" <<'PY'
import base64, gzip, re, struct, sys, zlib, os
data, out = sys.argv[1], sys.argv[2]
def put(target, name, b):
    with open(os.path.join(out, target, name), "wb") as f: f.write(b)

# NRRD: tooth.nrrd's real header with its first 4 KiB (truncated: the reader must say so), and
# the same header re-sized to a 16x12x5 box of its real samples in raw, gzip and ascii encodings.
tooth = open(os.path.join(data, "tooth_ct/tooth.nrrd"), "rb").read()
hdr_end = tooth.index(b"\n\n") + 2
hdr, body = tooth[:hdr_end], tooth[hdr_end:]
put("fuzz_nrrd", "tooth_head_4k.nrrd", tooth[:hdr_end + 4096])
small = re.sub(rb"sizes: [^\n]*", b"sizes: 16 12 5", hdr)
vox = body[:16 * 12 * 5]
put("fuzz_nrrd", "tooth_16x12x5_raw.nrrd", small + vox)
put("fuzz_nrrd", "tooth_16x12x5_gzip.nrrd",
    small.replace(b"encoding: raw", b"encoding: gzip") + gzip.compress(vox))
put("fuzz_nrrd", "tooth_16x12x5_ascii.nrrd",
    small.replace(b"encoding: raw", b"encoding: ascii") + " ".join(str(v) for v in vox).encode())
s16 = small.replace(b"type: uint8_t", b"type: short").replace(b"endian: little", b"endian: big")
put("fuzz_nrrd", "tooth_16x12x5_short_big.nrrd",
    s16 + b"".join(struct.pack(">h", v * 7 - 300) for v in vox))
put("fuzz_nrrd", "tooth_4d.nrrd",
    re.sub(rb"dimension: 3", b"dimension: 4", small).replace(b"sizes: 16 12 5", b"sizes: 8 6 5 2")
      .replace(b"kinds: domain domain domain", b"kinds: domain domain domain time")
      .replace(b"(0,0,1)\n", b"(0,0,1) none\n") + vox[:480])

# NIfTI: the real fuel.nii.gz (4 KiB) and the real 4D functional.nii (42 KiB), also gzipped.
put("fuzz_nifti", "fuel.nii.gz", open(os.path.join(data, "fuel_injection_cropped/fuel.nii.gz"), "rb").read())
fn = open(os.path.join(data, "nibabel_fmri_small/functional.nii"), "rb").read()
put("fuzz_nifti", "functional.nii", fn)
put("fuzz_nifti", "functional.nii.gz", gzip.compress(fn))

# VTI: hydrogen.vti's real XML (first 8 KiB: header and part of its zlib blocks), and the same
# document shape around a 6x5x4 box in every data encoding the reader knows.
hy = open(os.path.join(data, "hydrogen_atom/hydrogen.vti"), "rb").read()
put("fuzz_vti", "hydrogen_head_8k.vti", hy[:8192])
vals = [((i * 37) % 101) / 7.0 for i in range(6 * 5 * 4)]
raw = struct.pack("<%df" % len(vals), *vals)
def doc(attrs, fmt, payload, appended=b"", compressor=""):
    comp = (' compressor="%s"' % compressor) if compressor else ""
    return (b'<?xml version="1.0"?>\n<VTKFile type="ImageData" version="0.1" byte_order="LittleEndian"'
            b' header_type="UInt32"' + comp.encode() + b'>\n'
            b'  <ImageData WholeExtent="0 5 0 4 0 3" Origin="0 0 0" Spacing="1 1 1">\n'
            b'  <Piece Extent="0 5 0 4 0 3">\n    <PointData Scalars="probability_density">\n'
            b'      <DataArray type="Float32" Name="probability_density" format="' + fmt + b'"' + attrs + b'>\n'
            + payload + b'\n      </DataArray>\n    </PointData>\n  </Piece>\n  </ImageData>\n'
            + appended + b'</VTKFile>\n')
put("fuzz_vti", "ascii.vti", doc(b"", b"ascii", " ".join("%g" % v for v in vals).encode()))
put("fuzz_vti", "binary.vti", doc(b"", b"binary", base64.b64encode(struct.pack("<I", len(raw)) + raw)))
z = zlib.compress(raw)
put("fuzz_vti", "binary_zlib.vti", doc(b"", b"binary",
    base64.b64encode(struct.pack("<4I", 1, len(raw), len(raw), len(z))) + base64.b64encode(z),
    compressor="vtkZLibDataCompressor"))
put("fuzz_vti", "appended_raw.vti", doc(b' offset="0"', b"appended", b"",
    b'  <AppendedData encoding="raw">\n   _' + struct.pack("<I", len(raw)) + raw + b'\n  </AppendedData>\n'))

# Raw: the real HeadMRVolume.raw (48x62x42 uint8, per its .mhd) cut to whole slices, behind the
# 34 option bytes fuzz_raw decodes (dims x,y,z as int64, type, endian, offset as uint64).
head = open(os.path.join(data, "vtk_head_mr/HeadMRVolume.raw"), "rb").read()
def raw_seed(name, dims, typ, endian, offset, body):
    put("fuzz_raw", name, struct.pack("<3qBBQ", *dims, typ, endian, offset) + body)
raw_seed("head_48x62x2_u8", (48, 62, 2), 0, 0, 0, head[:48 * 62 * 2])
raw_seed("head_24x31x2_u16_big_off16", (24, 31, 2), 2, 1, 16, head[:16 + 24 * 31 * 2 * 2])
raw_seed("head_12x31x2_f32", (12, 31, 2), 8, 0, 0, head[:12 * 31 * 2 * 4])
raw_seed("head_huge_dims", (1 << 40, 1 << 40, 1), 9, 0, 0, head[:64])
PY

# MetaImage, legacy VTK, SLC, BOV: the real headers of vtk_head_mr, iron_protein, neghip and
# chi_field_chunk around a few of their real samples, in each encoding the readers know.
python3 - "$data" "$out" <<'PY'
import os, struct, sys, zlib
data, out = sys.argv[1], sys.argv[2]
def put(target, name, b):
    with open(os.path.join(out, target, name), "wb") as f: f.write(b)
head = open(os.path.join(data, "vtk_head_mr/HeadMRVolume.raw"), "rb").read()
mhd = open(os.path.join(data, "vtk_head_mr/HeadMRVolume.mhd"), "rb").read()
small = mhd.replace(b"DimSize = 48 62 42", b"DimSize = 16 12 5").replace(
    b"ElementDataFile = HeadMRVolume.raw", b"ElementDataFile = LOCAL")
vox = head[:16 * 12 * 5]
put("fuzz_metaimage", "head_16x12x5.mha", small + vox)
put("fuzz_metaimage", "head_16x12x5_zlib.mha",
    small.replace(b"ElementType", b"CompressedData = True\nElementType") + zlib.compress(vox))
put("fuzz_metaimage", "head_8x6x5_short_msb.mha",
    small.replace(b"DimSize = 16 12 5", b"DimSize = 8 6 5").replace(b"MET_UCHAR", b"MET_SHORT")
    .replace(b"ElementByteOrderMSB = False", b"ElementByteOrderMSB = True")
    + b"".join(struct.pack(">h", v * 9 - 400) for v in vox[:240]))
put("fuzz_metaimage", "head_headersize.mha",
    small.replace(b"ElementType", b"HeaderSize = 7\nElementType") + b"skipped" + vox)

iron = open(os.path.join(data, "iron_protein/ironProt.vtk"), "rb").read()
at = iron.index(b"LOOKUP_TABLE default\n") + len(b"LOOKUP_TABLE default\n")
put("fuzz_legacy_vtk", "iron_head_4k.vtk", iron[:at + 4096])
hdr = (iron[:at].replace(b"DIMENSIONS 68 68 68", b"DIMENSIONS 16 12 5")
       .replace(b"POINT_DATA 314432", b"POINT_DATA 960"))
ivox = iron[at + 68 * 68 * 30:at + 68 * 68 * 30 + 960]
put("fuzz_legacy_vtk", "iron_16x12x5_binary.vtk", hdr + ivox + b"\n")
put("fuzz_legacy_vtk", "iron_16x12x5_ascii.vtk",
    hdr.replace(b"BINARY", b"ASCII") + b" ".join(b"%d" % v for v in ivox) + b"\n")
put("fuzz_legacy_vtk", "iron_8x6x5_two_arrays.vtk",
    hdr.replace(b"16 12 5", b"8 6 5").replace(b"960", b"240").replace(b"unsigned_char", b"short")
    + b"".join(struct.pack(">h", v - 100) for v in ivox[:240]) + b"\nFIELD FieldData 1\nf 1 240 float\n"
    + b"".join(struct.pack(">f", v / 7.0) for v in ivox[:240]) + b"\n")

slc = open(os.path.join(data, "neghip/neghip.slc"), "rb").read()
put("fuzz_slc", "neghip.slc", slc)
put("fuzz_slc", "neghip_head_8k.slc", slc[:8192])
def rle(p):
    o, i = bytearray(), 0
    while i < len(p):
        r = 1
        while i + r < len(p) and r < 127 and p[i + r] == p[i]: r += 1
        if r >= 3: o += bytes([r, p[i]]); i += r; continue
        n = min(127, len(p) - i); o += bytes([0x80 | n]) + p[i:i + n]; i += n
    return bytes(o + b"\0")
shdr = b"11111\n16 12 5 8\n1.000000 1.000000 2.000000\n1 6 0 %d\n2 2 X" + bytes(12)
put("fuzz_slc", "head_16x12x5_raw.slc", shdr % 0 + vox)
put("fuzz_slc", "head_16x12x5_rle.slc",
    shdr % 1 + b"".join(b"\n%d X" % len(rle(vox[z * 192:(z + 1) * 192])) + rle(vox[z * 192:(z + 1) * 192])
                        for z in range(5)))

chi = open(os.path.join(data, "chi_field_chunk/chi_chunk_0_700_0_50x50x50.bov"), "rb").read()
bov = (b"TIME: 0.0\nDATA_FILE: fuzz.dat\nDATA_SIZE: 10 8 5\nDATA_FORMAT: FLOAT\nVARIABLE: chi\n"
       b"DATA_ENDIAN: LITTLE\nCENTERING: zonal\nBRICK_ORIGIN: 0 700 0\nBRICK_SIZE: 10 8 5\n"
       b"DATA_COMPONENTS: 1\n")
put("fuzz_bov", "chi_10x8x5.bov", bov + b"\0" + chi[:10 * 8 * 5 * 4])
put("fuzz_bov", "chi_offset_big.bov",
    bov.replace(b"LITTLE", b"BIG").replace(b"DATA_COMPONENTS", b"BYTE_OFFSET: 16\nDATA_COMPONENTS")
    + b"\0" + bytes(16) + b"".join(struct.pack(">f", struct.unpack("<f", chi[i:i + 4])[0])
                                   for i in range(0, 1600, 4)))
put("fuzz_bov", "chi_raw_data_only.bov", chi[:4096])
PY

# Zarr: .zarray, NUL, chunk 0 — tooth.nrrd's first samples as one 16x12x5 chunk, coded by
# numcodecs with each compressor (skipped where Debian's python3-numcodecs is missing).
/usr/bin/python3 - "$data" "$out" <<'PY' || echo "make_corpus: no numcodecs, fuzz_zarr gets no seeds" >&2
import json, os, sys
import numcodecs
data, out = sys.argv[1], sys.argv[2]
tooth = open(os.path.join(data, "tooth_ct/tooth.nrrd"), "rb").read()
vox = tooth[tooth.index(b"\n\n") + 2:][:16 * 12 * 5 * 2]
codecs = {"none": None, "blosc": numcodecs.Blosc(cname="lz4", shuffle=1), "zlib": numcodecs.Zlib(),
          "gzip": numcodecs.GZip(), "zstd": numcodecs.Zstd(), "lz4": numcodecs.LZ4()}
for name, c in codecs.items():
    for sep in ".", "/":
        meta = {"zarr_format": 2, "shape": [5, 12, 16], "chunks": [5, 12, 16], "dtype": "<u2",
                "compressor": c.get_config() if c else None, "fill_value": 0, "order": "C",
                "filters": None, "dimension_separator": sep}
        body = c.encode(vox) if c else vox
        with open(os.path.join(out, "fuzz_zarr", "tooth_%s_%s" % (name, "dot" if sep == "." else "slash")), "wb") as f:
            f.write(json.dumps(meta).encode() + b"\0" + bytes(body))
PY
# HDF5 and NetCDF: small files written by h5py and netCDF4 (Debian's python3 has them) in each
# layout and filter the readers take, and the first 64 KiB of the real WRF file.
mkdir -p "$out"/{fuzz_hdf5,fuzz_netcdf}
if /usr/bin/python3 -c "import h5py, netCDF4" 2>/dev/null; then
  /usr/bin/python3 - "$data" "$out" <<'PY'
import os, sys
import numpy as np, h5py, netCDF4
data, out = sys.argv[1], sys.argv[2]
v = (np.arange(6 * 5 * 4, dtype="f4").reshape(4, 5, 6) * 0.5).astype("f4")
for name, kw in [("contiguous", {}), ("chunked_gzip", dict(chunks=(2, 3, 3), compression="gzip")),
                 ("shuffle_fletcher", dict(chunks=(4, 5, 6), shuffle=True, fletcher32=True)),
                 ("scaleoffset", dict(chunks=(1, 5, 6), scaleoffset=2))]:
    with h5py.File(os.path.join(out, "fuzz_hdf5", name + ".h5"), "w") as f:
        f.create_dataset("data", data=v, **kw)
with h5py.File(os.path.join(out, "fuzz_hdf5", "series_4d.h5"), "w") as f:
    f.create_dataset("g/data", data=np.stack([v, v + 1]).astype(">i2"), chunks=(1, 2, 5, 6))
for fmt in ["NETCDF3_CLASSIC", "NETCDF3_64BIT_OFFSET", "NETCDF4"]:
    d = netCDF4.Dataset(os.path.join(out, "fuzz_netcdf", fmt.lower() + ".nc"), "w", format=fmt)
    for n, k in [("time", None), ("z", 4), ("y", 5), ("x", 6)]:
        d.createDimension(n, k)
    d.createVariable("x", "f8", ("x",))[:] = np.arange(6) * 0.5
    p = d.createVariable("t", "i2", ("time", "z", "y", "x"), fill_value=-1)
    p.scale_factor, p.add_offset = 0.1, 5.0
    p[:] = np.stack([v, v + 1])
    d.close()
wrf = os.path.join(data, "wrf_ci_test", "ci_test_file.nc")
if os.path.exists(wrf):
    open(os.path.join(out, "fuzz_netcdf", "wrf_head_64k.nc"), "wb").write(open(wrf, "rb").read()[:65536])
PY
else
  echo "make_corpus: h5py/netCDF4 not importable by /usr/bin/python3: HDF5 and NetCDF corpora empty" >&2
fi

# TIFF: small multi-page files written by tifffile from tooth.nrrd's first samples, in the
# layouts the reader decodes itself (plain, deflate, horizontal predictor, big-endian, strips of a
# few rows, LZW by Pillow) and one it leaves to OpenImageIO (tiled).
mkdir -p "$out/fuzz_tiff"
/usr/bin/python3 - "$data" "$out/fuzz_tiff" <<'PY' || echo "make_corpus: no tifffile, fuzz_tiff gets no seeds" >&2
import os, sys
import numpy as np, tifffile
data, out = sys.argv[1], sys.argv[2]
tooth = open(os.path.join(data, "tooth_ct/tooth.nrrd"), "rb").read()
body = tooth[tooth.index(b"\n\n") + 2:]
a = np.frombuffer(body[:16 * 12 * 5], np.uint8).reshape(5, 12, 16)
w = lambda name, v, **kw: tifffile.imwrite(os.path.join(out, name), v, **kw)
w("tooth_u8.tif", a)
w("tooth_u16_deflate.tif", a.astype(np.uint16) * 200, compression="zlib")
w("tooth_i16_predictor.tif", a.astype(np.int16) - 100, compression="zlib", predictor=True)
w("tooth_f32_be.tif", a.astype(">f4") / 7, byteorder=">")
w("tooth_u16_strips.tif", a.astype(np.uint16), rowsperstrip=5)
w("tooth_u8_tiled.tif", np.pad(a, ((0, 0), (0, 4), (0, 0))), tile=(16, 16))
try:  # LZW, through Pillow's libtiff
    from PIL import Image
    pages = [Image.fromarray(p) for p in a.astype(np.uint16) * 50]
    pages[0].save(os.path.join(out, "tooth_u16_lzw.tif"), compression="tiff_lzw", save_all=True,
                  append_images=pages[1:])
except ImportError:
    pass
PY

# Scenes (docs/SCENE.md): every key in its forms, and scene + NUL + ParaView preset pairs (the
# harness writes the part after the NUL as preset.json beside the scene).
python3 - "$out/fuzz_scene" <<'PY'
import json, os, sys
out = sys.argv[1]
tf = {"points": [[0, 0, 0, 0, 0], [0.4, 1, 0.5, 0, 0.2], [1, 1, 1, 1, 0.8]]}
def put(name, scene, preset=None):
    b = json.dumps(scene, indent=1).encode() if not isinstance(scene, bytes) else scene
    if preset is not None:
        b += b"\0" + (json.dumps(preset).encode() if not isinstance(preset, bytes) else preset)
    with open(os.path.join(out, name), "wb") as f: f.write(b)
put("minimal.json", {"data": "v.hybon", "transfer_function": tf})
put("complete.json", {
    "data": {"dtht": "runs/plume.dtht", "time": 12, "range": [0.25, 0.75]},
    "camera": {"eye": [10, 20, 30], "center": [1, 2, 3], "up": [0, 0, 1], "fov": 45},
    "image": {"width": 800, "height": 600, "background": [0.1, 0.2, 0.3, 1]},
    "transfer_function": tf, "distribution": "mean", "level": {"auto": True, "budget_ms": 50},
    "isosurfaces": [{"value": 0.5, "color": [1, 0.5, 0, 0.25]}, {"value": 0.7}],
    "shading": {"enabled": True, "light": [1, -1, 0.5], "ambient": 0.1, "diffuse": 0.8,
                "specular": 0.4, "shininess": 32}})
put("ortho_level.json", {"data": "/abs/v.hybon", "transfer_function": tf, "level": 3,
    "camera": {"eye": [0, 0, 5], "center": [0, 0, 0], "ortho_height": 2.5},
    "distribution": "gaussian", "shading": True, "isosurfaces": []})
put("auto_steps.json", {"data": {"dtht": "s.dtht"}, "level": "auto", "shading": False,
    "transfer_function": {"points": [[0, 0, 0, 0, 0], [1, 0, 0, 0, 0], [1, 1, 1, 1, 1], [2, 1, 1, 1, 0]]}})
put("errors.json", b'{"data": "v.hybon", "data": 1e999, "camera": {"fov": 0, "fovy": 1}, "x": [}')
presets = [
    {"Name": "Ramp", "ColorSpace": "RGB", "NanColor": [1, 0, 0], "RGBPoints": [0, 0, 0, 0, 10, 1, 0.5, 0.25]},
    {"Name": "Hat", "ColorSpace": "Diverging", "RGBPoints": [0, 0, 0, 1, 2, 1, 1, 1, 4, 1, 0, 0],
     "Points": [0, 0, 0.5, 0, 1, 0.5, 0.5, 0, 4, 0, 0.5, 0]},
    {"Name": "Wheel", "ColorSpace": "HSV", "RGBPoints": [0, 1, 0, 0, 1, 0, 0, 1]},
    {"Name": "Soft", "RGBPoints": [0, 0, 0, 0, 1, 1, 1, 1], "Points": [0, 0, 0.3, 0, 1, 1, 0.5, 0]}]
put("preset_first.json", {"data": "v.hybon", "transfer_function": {"paraview": "preset.json"}},
    presets)
put("preset_named_range.json", {"data": "v.hybon", "transfer_function":
    {"paraview": "preset.json", "name": "Hat", "range": [100, 300]}}, presets)
put("preset_single.json", {"data": "v.hybon", "transfer_function": {"paraview": "preset.json"}},
    {"RGBPoints": [-1, 0, 1, 0, -1, 1, 0, 0, 1, 0, 0, 1], "Points": [-1, 0, 0.5, 0, 1, 1, 0.5, 0]})
PY

# Stores: built by the tool itself from a small generated series (two sizes, every codec).
if [[ -n "$cli" && -x "$cli" ]]; then
  "$cli" generate plumes -o "$scratch/plumes" --dims 20,17,11 --steps 4 --seed 7 > /dev/null
  first="$(ls "$scratch"/plumes/*.nrrd | head -1)"
  for codec in none zstd lz4 blosc-lz4 blosc-zstd; do
    "$cli" hybon build "$first" -o "$out/fuzz_hybon/plume_b8_$codec.hybon" --brick 8 \
      --codec "$codec" > /dev/null
    "$cli" dtht build "$scratch/plumes" -o "$out/fuzz_dtht/plume_b8_$codec.dtht" --brick 8 \
      --bins 6 --codec "$codec" > /dev/null
  done
  "$cli" hybon build "$first" -o "$out/fuzz_hybon/plume_b8_zfp.hybon" --brick 8 --codec zfp \
    --tolerance 1% > /dev/null
  "$cli" hybon build "$first" -o "$out/fuzz_hybon/plume_tent_eps.hybon" --brick 8 --filter tent \
    --epsilon 0.05 > /dev/null
  "$cli" dtht build "$scratch/plumes" -o "$out/fuzz_dtht/plume_keyall.dtht" --brick 8 --bins 4 \
    --keyframes all --list-threshold 0.3 > /dev/null
  "$cli" dtht build "$scratch/plumes" -o "$out/fuzz_dtht/plume_quantize.dtht" --brick 8 --bins 6 \
    --codec quantize --tolerance 0.5% > /dev/null
  # An 8-bit level 0 (packed, planar-predicted) with background, coded and not.
  tail -c $((20 * 17 * 11)) "$first" > "$scratch/u8.raw"
  for codec in none blosc-zstd; do
    "$cli" hybon build "$scratch/u8.raw" --dims 20,17,11 --type uint8 --background 0 --brick 8 \
      --codec "$codec" -o "$out/fuzz_hybon/u8_b8_$codec.hybon" > /dev/null
  done
  cp "$first" "$out/fuzz_nrrd/plume_step0.nrrd"
else
  echo "make_corpus: no volstream binary (set VOLSTREAM_CLI): store corpora left empty" >&2
fi
# What earlier runs found (kept as regression inputs) seeds the targets that found them.
for f in "$(dirname "${BASH_SOURCE[0]}")"/regressions/*; do
  t="fuzz_${f##*/}"; t="${t%%-*}"
  [[ -d "$out/$t" ]] && cp "$f" "$out/$t/"
done
for d in "$out"/*/; do echo "$(basename "$d"): $(ls "$d" | wc -l) seeds, $(du -sk "$d" | cut -f1) KiB"; done
