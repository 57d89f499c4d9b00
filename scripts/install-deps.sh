#!/usr/bin/env bash
# Installs the Debian 12 packages volstream builds and runs with, when any of them is missing.
# Usage: scripts/install-deps.sh [--bench] [--mpi]   (--bench adds what the Python comparison scripts
# use; --mpi adds Open MPI, IceT (from ParaView, about 565 MB) and mpi4py for -DVOLSTREAM_MPI=ON)
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config git
  pocl-opencl-icd ocl-icd-opencl-dev opencl-c-headers opencl-clhpp-headers clinfo
  libglm-dev libopenimageio-dev fonts-dejavu-core
  nlohmann-json3-dev libcli11-dev zlib1g-dev libzstd-dev liblz4-dev libxxhash-dev
  libblosc-dev libzfp-dev libhdf5-dev libnetcdf-dev  # codecs; the HDF5 and NetCDF readers
  libgtest-dev libgmock-dev libbenchmark-dev clang-format-14
  python3-vtk9 python3-numpy  # independent writers of the MetaImage and legacy VTK test fixtures
  python3-zarr python3-numcodecs python3-tifffile python3-pil  # independent Zarr / TIFF / PNG writers and readers
  python3-h5py python3-netcdf4  # independent writers of the HDF5 and NetCDF test fixtures
  pybind11-dev python3-dev python3-pytest python3-matplotlib python3-nibabel  # the Python module and its tests
)
for arg in "$@"; do
  case "$arg" in
    --bench) packages+=(python3-numpy python3-matplotlib python3-zfpy) ;;  # zfpy: bench/dtht_vs_zfp.py
    --mpi) packages+=(libopenmpi-dev openmpi-bin paraview-dev python3-mpi4py) ;;  # mpi4py: the module's comm=
    *) ;;  # other arguments are ignored, as before
  esac
done

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if [[ ${#missing[@]} -eq 0 ]]; then
  exit 0
fi

echo "volstream: installing ${missing[*]}" >&2
sudo=""
if [[ $(id -u) -ne 0 ]]; then
  command -v sudo >/dev/null || { echo "volstream: need root (or sudo) to install ${missing[*]}" >&2; exit 1; }
  sudo="sudo"
fi
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -qq
$sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
