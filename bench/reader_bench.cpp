// Reader throughput: streams one 512x512x256 float32 volume in z-slabs through every reader
// (raw, NRRD raw/gzip, NIfTI .nii/.nii.gz, VTI appended raw/zlib) and, as baselines, reads the
// same files with plain pread (what `cat` does) and plain zlib inflate loops.
//
// Files are written once to $VOLSTREAM_BENCH_DIR (default /tmp/volstream-reader-bench) and reused
// by later runs and by bench/reader_throughput.sh. $VOLSTREAM_BENCH_NZ shrinks the volume's z.
#include <benchmark/benchmark.h>
#include <fcntl.h>
#include <unistd.h>
#include <zlib.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "volstream/io/volume_source.h"

namespace {

namespace fs = std::filesystem;

constexpr int64_t kX = 512, kY = 512;
constexpr uint32_t kVtiBlock = 32768;  // VTK's default block size
constexpr int64_t kSlab = 16;          // slices per readSlab call (16 MiB of float32)

int64_t volumeZ() {
    const char* env = std::getenv("VOLSTREAM_BENCH_NZ");
    return env ? std::max<int64_t>(1, std::atoll(env)) : 256;
}

fs::path benchDir() {
    const char* env = std::getenv("VOLSTREAM_BENCH_DIR");
    return env ? fs::path(env) : fs::temp_directory_path() / "volstream-reader-bench";
}

/// A smooth field with a little noise: compresses about as badly as real float32 simulation data.
std::vector<float> makeVolume(int64_t nz) {
    std::vector<float> v(static_cast<size_t>(kX * kY * nz));
    std::mt19937 rng(42);
    std::normal_distribution<float> noise(0.0f, 0.05f);
    for (int64_t z = 0; z < nz; ++z)
        for (int64_t y = 0; y < kY; ++y)
            for (int64_t x = 0; x < kX; ++x)
                v[static_cast<size_t>((z * kY + y) * kX + x)] =
                    100.0f * std::sin(0.03f * x) * std::cos(0.02f * y + 0.01f * z) + 0.1f * z +
                    noise(rng);
    return v;
}

void writeAll(std::ofstream& f, const void* data, size_t n) {
    f.write(static_cast<const char*>(data), static_cast<std::streamsize>(n));
    if (!f) throw std::runtime_error("write failed");
}

/// Streams `n` bytes through deflate into `f` (windowBits 31: gzip).
void writeGzip(std::ofstream& f, const void* data, size_t n) {
    z_stream zs{};
    if (deflateInit2(&zs, Z_DEFAULT_COMPRESSION, Z_DEFLATED, 31, 8, Z_DEFAULT_STRATEGY) != Z_OK)
        throw std::runtime_error("deflateInit2");
    std::vector<unsigned char> out(size_t(1) << 20);
    const auto* p = static_cast<const unsigned char*>(data);
    size_t done = 0;
    int rc = Z_OK;
    do {
        const size_t chunk = std::min<size_t>(n - done, size_t(1) << 24);
        zs.next_in = const_cast<unsigned char*>(p + done);
        zs.avail_in = static_cast<uInt>(chunk);
        done += chunk;
        const int flush = done == n ? Z_FINISH : Z_NO_FLUSH;
        do {
            zs.next_out = out.data();
            zs.avail_out = static_cast<uInt>(out.size());
            rc = deflate(&zs, flush);
            writeAll(f, out.data(), out.size() - zs.avail_out);
        } while (zs.avail_out == 0);
    } while (done < n);
    deflateEnd(&zs);
    if (rc != Z_STREAM_END) throw std::runtime_error("deflate");
}

std::string nrrdHeader(int64_t nz, const char* encoding) {
    return "NRRD0004\ntype: float\ndimension: 3\nsizes: 512 512 " + std::to_string(nz) +
           "\nendian: little\nencoding: " + encoding + "\nspacings: 1 1 1\n\n";
}

std::vector<char> niftiHeader(int64_t nz) {
    std::vector<char> h(352, 0);
    auto put = [&](size_t at, auto v) { std::memcpy(h.data() + at, &v, sizeof(v)); };
    put(0, int32_t{348});
    const int16_t dim[8] = {3, int16_t(kX), int16_t(kY), int16_t(nz), 1, 1, 1, 1};
    std::memcpy(h.data() + 40, dim, sizeof(dim));
    put(70, int16_t{16});  // DT_FLOAT32
    put(72, int16_t{32});
    const float pixdim[8] = {1, 1, 1, 1, 1, 1, 1, 1};
    std::memcpy(h.data() + 76, pixdim, sizeof(pixdim));
    put(108, 352.0f);  // vox_offset
    put(112, 1.0f);    // scl_slope
    std::memcpy(h.data() + 344, "n+1\0", 4);
    return h;
}

/// Appended-raw VTI; with zlib, blocks of kVtiBlock bytes. Returns nothing; throws on failure.
void writeVti(const fs::path& path, const std::vector<float>& v, int64_t nz, bool zlib) {
    const size_t bytes = v.size() * 4;
    std::string header =
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"1.0\" "
        "byte_order=\"LittleEndian\" header_type=\"UInt64\"";
    if (zlib) header += " compressor=\"vtkZLibDataCompressor\"";
    const std::string extent = "0 511 0 511 0 " + std::to_string(nz - 1);
    header += ">\n  <ImageData WholeExtent=\"" + extent +
              "\" Origin=\"0 0 0\" Spacing=\"1 1 1\">\n    <Piece Extent=\"" + extent +
              "\">\n      <PointData Scalars=\"f\">\n        <DataArray type=\"Float32\" "
              "Name=\"f\" format=\"appended\" offset=\"0\"/>\n      </PointData>\n    </Piece>\n"
              "  </ImageData>\n  <AppendedData encoding=\"raw\">\n   _";
    std::ofstream f(path, std::ios::binary | std::ios::trunc);
    writeAll(f, header.data(), header.size());
    const auto* p = reinterpret_cast<const unsigned char*>(v.data());
    if (!zlib) {
        const uint64_t n = bytes;
        writeAll(f, &n, 8);
        writeAll(f, p, bytes);
    } else {
        const uint64_t nb = (bytes + kVtiBlock - 1) / kVtiBlock;
        std::vector<uint64_t> h{nb, kVtiBlock, bytes % kVtiBlock};
        std::vector<unsigned char> blocks;
        std::vector<unsigned char> tmp(compressBound(kVtiBlock));
        for (uint64_t b = 0; b < nb; ++b) {
            const size_t len = std::min<size_t>(kVtiBlock, bytes - b * kVtiBlock);
            uLongf out = tmp.size();
            if (compress2(tmp.data(), &out, p + b * kVtiBlock, len, Z_DEFAULT_COMPRESSION) != Z_OK)
                throw std::runtime_error("compress2");
            h.push_back(out);
            blocks.insert(blocks.end(), tmp.begin(), tmp.begin() + static_cast<ptrdiff_t>(out));
        }
        writeAll(f, h.data(), h.size() * 8);
        writeAll(f, blocks.data(), blocks.size());
    }
    const std::string tail = "\n  </AppendedData>\n</VTKFile>\n";
    writeAll(f, tail.data(), tail.size());
}

struct BenchFile {
    std::string name;  // benchmark label
    fs::path path;
    bool gzip = false;     // a gzip member stream after headerBytes
    bool vtiZlib = false;  // VTI zlib blocks
    uint64_t headerBytes = 0;
};

/// Writes the files unless a previous run left them (a stamp records the volume's z).
std::vector<BenchFile> prepareFiles(int64_t nz) {
    const fs::path dir = benchDir();
    fs::create_directories(dir);
    std::vector<BenchFile> files = {
        {"raw", dir / "vol.raw"},
        {"nrrd_raw", dir / "vol_raw.nrrd"},
        {"nrrd_gzip", dir / "vol_gzip.nrrd", true, false, nrrdHeader(nz, "gzip").size()},
        {"nii", dir / "vol.nii"},
        {"nii_gz", dir / "vol.nii.gz", true, false, 0},
        {"vti_raw", dir / "vol_raw.vti"},
        {"vti_zlib", dir / "vol_zlib.vti", false, true, 0},
    };
    const fs::path stamp = dir / ("stamp_nz" + std::to_string(nz));
    bool have = fs::exists(stamp);
    for (const BenchFile& f : files) have = have && fs::exists(f.path);
    if (have) return files;

    std::cerr << "writing benchmark files to " << dir << " ..." << std::endl;
    const std::vector<float> v = makeVolume(nz);
    const size_t bytes = v.size() * 4;
    auto plain = [&](const fs::path& p, const std::string& header) {
        std::ofstream f(p, std::ios::binary | std::ios::trunc);
        writeAll(f, header.data(), header.size());
        writeAll(f, v.data(), bytes);
    };
    std::thread t1([&] {
        std::ofstream f(dir / "vol_gzip.nrrd", std::ios::binary | std::ios::trunc);
        const std::string h = nrrdHeader(nz, "gzip");
        writeAll(f, h.data(), h.size());
        writeGzip(f, v.data(), bytes);
    });
    std::thread t2([&] {
        std::ofstream f(dir / "vol.nii.gz", std::ios::binary | std::ios::trunc);
        std::vector<char> h = niftiHeader(nz);
        h.insert(h.end(), reinterpret_cast<const char*>(v.data()),
                 reinterpret_cast<const char*>(v.data()) + bytes);
        writeGzip(f, h.data(), h.size());
    });
    writeVti(dir / "vol_zlib.vti", v, nz, true);
    plain(dir / "vol.raw", "");
    plain(dir / "vol_raw.nrrd", nrrdHeader(nz, "raw"));
    const std::vector<char> nh = niftiHeader(nz);
    plain(dir / "vol.nii", std::string(nh.begin(), nh.end()));
    writeVti(dir / "vol_raw.vti", v, nz, false);
    t1.join();
    t2.join();
    std::ofstream(stamp) << nz << "\n";
    return files;
}

/// Reads the file once so every benchmark measures page-cached reads, not the disk.
void warmCache(const fs::path& path) {
    const int fd = ::open(path.c_str(), O_RDONLY);
    if (fd < 0) return;
    std::vector<char> buf(size_t(1) << 20);
    off_t at = 0;
    for (ssize_t got; (got = ::pread(fd, buf.data(), buf.size(), at)) > 0;) at += got;
    ::close(fd);
}

/// The whole volume in kSlab-slice slabs through openVolume.
void BM_Read(benchmark::State& state, BenchFile file, int64_t nz) {
    warmCache(file.path);
    vs::io::OpenOptions o;
    if (file.name == "raw") {
        o.raw = true;
        o.rawDims = {kX, kY, nz};
        o.rawType = vs::ScalarType::kFloat32;
    }
    std::vector<float> slab(static_cast<size_t>(kX * kY * kSlab));
    uint64_t stored = 0;
    for (auto _ : state) {
        auto src = vs::io::openVolume(file.path.string(), o);
        if (!src.ok()) {
            state.SkipWithError(src.status().toString().c_str());
            return;
        }
        stored = (*src)->info().storedBytes;
        for (int64_t z = 0; z < nz; z += kSlab) {
            const vs::Status st = (*src)->readSlabNative(z, std::min(kSlab, nz - z), slab.data());
            if (!st.ok()) {
                state.SkipWithError(st.toString().c_str());
                return;
            }
        }
        benchmark::DoNotOptimize(slab.data());
    }
    state.SetBytesProcessed(state.iterations() * kX * kY * nz * 4);
    state.counters["file_MB"] = static_cast<double>(fs::file_size(file.path)) / 1e6;
    state.counters["stored_MB"] = static_cast<double>(stored) / 1e6;
}

/// What `cat FILE > /dev/null` does: 1 MiB preads front to back.
void BM_Pread(benchmark::State& state, BenchFile file) {
    warmCache(file.path);
    const int fd = ::open(file.path.c_str(), O_RDONLY);
    if (fd < 0) {
        state.SkipWithError("cannot open");
        return;
    }
    std::vector<char> buf(size_t(1) << 20);
    uint64_t total = 0;
    for (auto _ : state) {
        total = 0;
        for (;;) {
            const ssize_t got = ::pread(fd, buf.data(), buf.size(), static_cast<off_t>(total));
            if (got <= 0) break;
            total += static_cast<uint64_t>(got);
        }
        benchmark::DoNotOptimize(buf.data());
    }
    ::close(fd);
    state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * total));
}

/// Plain zlib: inflate the gzip stream after the header with 1 MiB buffers (zcat without the
/// write).
void BM_GzipInflate(benchmark::State& state, BenchFile file) {
    std::ifstream f(file.path, std::ios::binary);
    std::string data((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    std::vector<unsigned char> out(size_t(1) << 20);
    uint64_t produced = 0;
    for (auto _ : state) {
        z_stream zs{};
        inflateInit2(&zs, 31);
        zs.next_in = reinterpret_cast<Bytef*>(data.data() + file.headerBytes);
        zs.avail_in = static_cast<uInt>(data.size() - file.headerBytes);
        produced = 0;
        int rc = Z_OK;
        while (rc == Z_OK) {
            zs.next_out = out.data();
            zs.avail_out = static_cast<uInt>(out.size());
            rc = inflate(&zs, Z_NO_FLUSH);
            produced += out.size() - zs.avail_out;
        }
        inflateEnd(&zs);
        if (rc != Z_STREAM_END) {
            state.SkipWithError("inflate failed");
            return;
        }
        benchmark::DoNotOptimize(out.data());
    }
    state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * produced));
}

/// Plain zlib: uncompress() every VTI block from memory into one 32 KiB buffer.
void BM_VtiBlocksInflate(benchmark::State& state, BenchFile file) {
    std::ifstream f(file.path, std::ios::binary);
    std::string data((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    const size_t at = data.find("   _") + 4;
    uint64_t nb = 0;
    std::memcpy(&nb, data.data() + at, 8);
    std::vector<uint64_t> sizes(nb);
    std::memcpy(sizes.data(), data.data() + at + 24, nb * 8);
    std::vector<unsigned char> out(kVtiBlock);
    uint64_t produced = 0;
    for (auto _ : state) {
        const unsigned char* p =
            reinterpret_cast<const unsigned char*>(data.data()) + at + 24 + nb * 8;
        produced = 0;
        for (uint64_t b = 0; b < nb; ++b) {
            uLongf len = out.size();
            if (uncompress(out.data(), &len, p, sizes[b]) != Z_OK) {
                state.SkipWithError("uncompress failed");
                return;
            }
            p += sizes[b];
            produced += len;
        }
        benchmark::DoNotOptimize(out.data());
    }
    state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * produced));
}

}  // namespace

int main(int argc, char** argv) {
    benchmark::Initialize(&argc, argv);
    const int64_t nz = volumeZ();
    std::vector<BenchFile> files;
    try {
        files = prepareFiles(nz);
    } catch (const std::exception& e) {
        std::cerr << "reader_bench: cannot write benchmark files: " << e.what() << std::endl;
        return 1;
    }
    for (const BenchFile& f : files) {
        benchmark::RegisterBenchmark(("read/" + f.name).c_str(), BM_Read, f, nz)
            ->Unit(benchmark::kMillisecond)
            ->UseRealTime();
        benchmark::RegisterBenchmark(("pread/" + f.name).c_str(), BM_Pread, f)
            ->Unit(benchmark::kMillisecond)
            ->UseRealTime();
        if (f.gzip)
            benchmark::RegisterBenchmark(("inflate/" + f.name).c_str(), BM_GzipInflate, f)
                ->Unit(benchmark::kMillisecond)
                ->UseRealTime();
        if (f.vtiZlib)
            benchmark::RegisterBenchmark(("inflate/" + f.name).c_str(), BM_VtiBlocksInflate, f)
                ->Unit(benchmark::kMillisecond)
                ->UseRealTime();
    }
    benchmark::RunSpecifiedBenchmarks();
    benchmark::Shutdown();
    return 0;
}
