// `volstream hybon build` + `hybon extract --histogram` as a user runs them: the full histograms
// of a small volume against an independent computation (filter weights of the level-0 samples
// composed first, then binned), and against the extracted μ those weights must reproduce.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "cli_runner.h"
#include "volstream/core/types.h"
#include "volstream/io/codec.h"
#include "volstream/io/hybon_format.h"
#include "volstream/io/volume_source.h"
#include "volstream/io/volume_writer.h"

namespace vs::test {
namespace {

struct Hist {
    int bins = 0;
    Dims3 dims;
    std::vector<float> data;
};

/// Reads the raw 4D NRRD `hybon extract --histogram` writes (attached header, "sizes: B X Y Z").
Hist readHistNrrd(const std::string& path) {
    const std::string bytes = readFile(path);
    Hist h;
    const size_t end = bytes.find("\n\n");
    const size_t sizes = bytes.find("sizes: ");
    EXPECT_NE(end, std::string::npos);
    EXPECT_NE(sizes, std::string::npos);
    if (end == std::string::npos || sizes == std::string::npos) return h;
    long long b, x, y, z;
    EXPECT_EQ(std::sscanf(bytes.c_str() + sizes, "sizes: %lld %lld %lld %lld", &b, &x, &y, &z), 4);
    h.bins = int(b);
    h.dims = {x, y, z};
    const size_t n = size_t(b * x * y * z);
    EXPECT_EQ(bytes.size() - (end + 2), n * sizeof(float));
    h.data.resize(n);
    std::memcpy(h.data.data(), bytes.data() + end + 2, std::min(n * 4, bytes.size() - end - 2));
    return h;
}

Dims3 half(const Dims3& d) { return {(d.x + 1) / 2, (d.y + 1) / 2, (d.z + 1) / 2}; }

/// Per voxel of `level`, the weight of every level-0 sample: DESIGN §3's taps, renormalised over
/// the taps on valid (non-NaN) voxels at each level, composed level by level. Dense: small inputs.
std::vector<std::vector<double>> composedWeights(const std::vector<float>& v, const Dims3& d0,
                                                 const std::vector<int>& taps, int level) {
    const int first = 1 - int(taps.size()) / 2;
    const size_t n0 = size_t(d0.count());
    std::vector<std::vector<double>> w(n0);
    for (size_t i = 0; i < n0; ++i)
        if (!std::isnan(v[i])) w[i].assign(n0, 0.0), w[i][i] = 1.0;
    Dims3 d = d0;
    for (int l = 0; l < level; ++l) {
        const Dims3 c = half(d);
        std::vector<std::vector<double>> cw(size_t(c.count()));
        for (int64_t z = 0; z < c.z; ++z)
            for (int64_t y = 0; y < c.y; ++y)
                for (int64_t x = 0; x < c.x; ++x) {
                    std::vector<double> acc(n0, 0.0);
                    double sw = 0;
                    for (size_t k = 0; k < taps.size(); ++k)
                        for (size_t j = 0; j < taps.size(); ++j)
                            for (size_t i = 0; i < taps.size(); ++i) {
                                const int64_t fx = 2 * x + first + int64_t(i);
                                const int64_t fy = 2 * y + first + int64_t(j);
                                const int64_t fz = 2 * z + first + int64_t(k);
                                if (fx < 0 || fy < 0 || fz < 0 || fx >= d.x || fy >= d.y ||
                                    fz >= d.z)
                                    continue;
                                const auto& src = w[size_t((fz * d.y + fy) * d.x + fx)];
                                if (src.empty()) continue;  // background
                                const double t = double(taps[i]) * taps[j] * taps[k];
                                sw += t;
                                for (size_t s = 0; s < n0; ++s) acc[s] += t * src[s];
                            }
                    if (sw == 0) continue;
                    for (double& a : acc) a /= sw;
                    cw[size_t((z * c.y + y) * c.x + x)] = std::move(acc);
                }
        w.swap(cw);
        d = c;
    }
    return w;
}

TEST(HybonCli, ExtractHistogramMatchesComposedFilterWeights) {
    TempDir dir;
    const Dims3 d{13, 10, 7};
    std::mt19937 rng(31);
    std::uniform_real_distribution<float> u(-2.0f, 5.0f);
    std::vector<float> v(size_t(d.count()));
    for (float& x : v) x = rng() % 10 == 0 ? std::numeric_limits<float>::quiet_NaN() : u(rng);
    for (int64_t y = 0; y < 8; ++y)  // a background corner column: coarse background voxels
        for (int64_t x = 0; x < 8; ++x)
            for (int64_t z = 0; z < d.z; ++z)
                v[size_t((z * d.y + y) * d.x + x)] = std::numeric_limits<float>::quiet_NaN();
    ASSERT_TRUE(io::writeNrrd(dir.file("in.nrrd"), d, v.data()).ok());
    double lo = INFINITY, hi = -INFINITY;
    for (float x : v)
        if (!std::isnan(x)) lo = std::min(lo, double(x)), hi = std::max(hi, double(x));

    const std::vector<std::pair<std::string, std::vector<int>>> filters = {{"box", {1, 1}},
                                                                           {"tent", {1, 3, 3, 1}}};
    for (const auto& [name, taps] : filters) {
        const std::string store = dir.file(name + ".hybon");
        RunResult b = runCli(
            "hybon build " + dir.file("in.nrrd") + " -o " + store + " --brick 8 --filter " + name,
            dir);
        ASSERT_EQ(b.exitCode, 0) << b.err;
        EXPECT_NE(b.out.find("levels"), std::string::npos) << b.out;
        for (int level : {1, 2}) {
            const std::string prefix = dir.file(name + "_l" + std::to_string(level));
            RunResult e = runCli("hybon extract " + store + " --level " + std::to_string(level) +
                                     " -o " + prefix + " --histogram",
                                 dir);
            ASSERT_EQ(e.exitCode, 0) << e.err;
            RunResult m = runCli(
                "hybon extract " + store + " --level " + std::to_string(level) + " -o " + prefix,
                dir);
            ASSERT_EQ(m.exitCode, 0) << m.err;
            const Hist h = readHistNrrd(prefix + "_hist.nrrd");
            ASSERT_EQ(h.bins, 256);
            Dims3 c = d;
            for (int l = 0; l < level; ++l) c = half(c);
            ASSERT_EQ(h.dims, c);
            auto mu = io::openVolume(prefix + "_mu.nrrd");
            ASSERT_TRUE(mu.ok()) << mu.status().toString();
            std::vector<float> muv(size_t(c.count()));
            ASSERT_TRUE((*mu)->readSlab(0, c.z, muv.data()).ok());

            const auto w = composedWeights(v, d, taps, level);
            int64_t background = 0;
            for (size_t i = 0; i < size_t(c.count()); ++i) {
                const float* got = h.data.data() + i * 256;
                double sum = 0;
                for (int k = 0; k < 256; ++k) sum += got[k];
                if (w[i].empty()) {  // background: an all-zero histogram and NaN μ
                    ++background;
                    EXPECT_EQ(sum, 0.0) << name << " level " << level << " voxel " << i;
                    EXPECT_TRUE(std::isnan(muv[i]));
                    continue;
                }
                EXPECT_NEAR(sum, 1.0, 1e-5) << name << " level " << level << " voxel " << i;
                std::vector<double> want(256, 0.0);
                double mean = 0;
                for (size_t s = 0; s < v.size(); ++s) {
                    if (w[i][s] == 0) continue;
                    const double t = (double(v[s]) - lo) / (hi - lo) * 256.0;
                    want[size_t(std::clamp(std::floor(t), 0.0, 255.0))] += w[i][s];
                    mean += w[i][s] * double(v[s]);
                }
                for (int k = 0; k < 256; ++k)
                    ASSERT_NEAR(got[k], want[size_t(k)], 1e-6)
                        << name << " level " << level << " voxel " << i << " bin " << k;
                // The same weights give the store's μ (DESIGN §3: μ' = Σ w μ).
                EXPECT_NEAR(muv[i], mean, 1e-5 * (hi - lo)) << name << " voxel " << i;
            }
            EXPECT_GT(background, 0);
        }
    }
}

TEST(HybonCli, ExtractHistogramRefusesLargeVolumesAndMissingLevels) {
    TempDir dir;
    const Dims3 d{130, 129, 129};  // over the 128³ limit of the full-histogram mode
    std::vector<float> v(size_t(d.count()), 1.5f);
    v[7] = 3.0f;
    ASSERT_TRUE(io::writeNrrd(dir.file("big.nrrd"), d, v.data()).ok());
    RunResult b =
        runCli("hybon build " + dir.file("big.nrrd") + " -o " + dir.file("big.hybon"), dir);
    ASSERT_EQ(b.exitCode, 0) << b.err;
    RunResult e = runCli("hybon extract " + dir.file("big.hybon") + " --level 1 -o " +
                             dir.file("h") + " --histogram",
                         dir);
    expectOneLineError(e, "128^3");
    EXPECT_FALSE(std::filesystem::exists(dir.file("h_hist.nrrd")));
    const Dims3 s{9, 8, 7};
    std::vector<float> sv(size_t(s.count()), 2.0f);
    ASSERT_TRUE(io::writeNrrd(dir.file("small.nrrd"), s, sv.data()).ok());
    ASSERT_EQ(runCli("hybon build " + dir.file("small.nrrd") + " -o " + dir.file("s.hybon"), dir)
                  .exitCode,
              0);
    RunResult m = runCli(
        "hybon extract " + dir.file("s.hybon") + " --level 99 -o " + dir.file("h") + " --histogram",
        dir);
    expectOneLineError(m, "level 99");
}

TEST(HybonCli, CodecsToleranceAndInfoJson) {
    TempDir dir;
    const Dims3 d{21, 18, 17};
    std::vector<float> v(size_t(d.count()));
    for (size_t i = 0; i < v.size(); ++i) v[i] = float(std::sin(0.01 * double(i)) * 200.0);
    ASSERT_TRUE(io::writeNrrd(dir.file("v.nrrd"), d, v.data()).ok());
    const std::string in = "hybon build " + dir.file("v.nrrd") + " --brick 8 -o ";
    expectOneLineError(runCli(in + dir.file("a.hybon") + " --codec zfp", dir), "--tolerance");
    expectOneLineError(runCli(in + dir.file("a.hybon") + " --codec zstd --tolerance 1", dir),
                       "lossless");
    expectOneLineError(runCli(in + dir.file("a.hybon") + " --codec zfp --tolerance -1", dir),
                       "positive");
    expectOneLineError(runCli(in + dir.file("a.hybon") + " --codec zfp --tolerance nan", dir),
                       "--tolerance");
    expectOneLineError(runCli(in + dir.file("a.hybon") + " --codec zfp --tolerance 1x", dir),
                       "not a tolerance");
    EXPECT_FALSE(std::filesystem::exists(dir.file("a.hybon")));

    // The default codec, then zfp at 0.5% of the range.
    RunResult plain = runCli(in + dir.file("d.hybon"), dir);
    ASSERT_EQ(plain.exitCode, 0) << plain.err;
    RunResult lossy = runCli(in + dir.file("z.hybon") + " --codec zfp --tolerance 0.5%", dir);
    ASSERT_EQ(lossy.exitCode, 0) << lossy.err;
    EXPECT_NE(lossy.out.find("tolerance"), std::string::npos) << lossy.out;

    RunResult di = runCli("info " + dir.file("d.hybon") + " --json", dir);
    ASSERT_EQ(di.exitCode, 0) << di.err;
    const auto dj = nlohmann::json::parse(di.out);
    EXPECT_EQ(dj["format"], "hybon");
    EXPECT_EQ(dj["version"], io::kHybonVersion);
    EXPECT_EQ(dj["codec"], io::codecName(io::defaultLosslessCodec()));
    EXPECT_EQ(dj["lossy"], false);
    EXPECT_TRUE(dj["tolerance"].is_null());
    EXPECT_EQ(dj["dims"], nlohmann::json({21, 18, 17}));
    EXPECT_EQ(dj["brick"], 8);
    EXPECT_EQ(dj["sample_types"]["level0"], "float32");
    EXPECT_EQ(dj["sample_types"]["mu"], "float32");
    EXPECT_EQ(dj["sample_types"]["sigma"], "uint16");
    EXPECT_EQ(dj["bytes"]["file"], std::filesystem::file_size(dir.file("d.hybon")));
    ASSERT_EQ(dj["per_level"].size(), dj["levels"].get<size_t>());
    uint64_t sum = 0;
    for (const auto& l : dj["per_level"]) sum += l["bytes"].get<uint64_t>();
    EXPECT_EQ(sum, dj["bytes"]["payload"].get<uint64_t>());

    RunResult zi = runCli("info " + dir.file("z.hybon") + " --json", dir);
    ASSERT_EQ(zi.exitCode, 0) << zi.err;
    const auto zj = nlohmann::json::parse(zi.out);
    EXPECT_EQ(zj["codec"], "zfp");
    EXPECT_EQ(zj["lossy"], true);
    EXPECT_EQ(zj["lossless_codec"], io::codecName(io::defaultLosslessCodec()));
    const double range = zj["value_range"][1].get<double>() - zj["value_range"][0].get<double>();
    EXPECT_NEAR(zj["tolerance"].get<double>(), 0.005 * range, 1e-9 * range);
    EXPECT_LT(zj["bytes"]["file"].get<uint64_t>(), dj["bytes"]["file"].get<uint64_t>());

    // The text form names the codec and tolerance too; a store under any name is told by its
    // magic.
    std::filesystem::copy_file(dir.file("z.hybon"), dir.file("z.bin"));
    RunResult zt = runCli("info " + dir.file("z.bin"), dir);
    ASSERT_EQ(zt.exitCode, 0) << zt.err;
    EXPECT_NE(zt.out.find("codec zfp"), std::string::npos) << zt.out;
    EXPECT_NE(zt.out.find("tolerance"), std::string::npos) << zt.out;
}

// A uint8 input keeps its type at level 0 (store version 3): info says so, the store is smaller
// than the input as float32 would make it, and extract gives back the input's samples exactly.
TEST(HybonCli, Uint8InputKeepsItsTypeAtLevelZero) {
    TempDir dir;
    const Dims3 d{40, 36, 30};
    std::vector<uint8_t> v(size_t(d.count()));
    for (size_t i = 0; i < v.size(); ++i) v[i] = uint8_t((i * 37 + i / 40 * 11) % 251);
    {
        std::ofstream f(dir.file("v.raw"), std::ios::binary);
        f.write(reinterpret_cast<const char*>(v.data()), std::streamsize(v.size()));
    }
    const std::string raw = dir.file("v.raw") + " --dims 40,36,30 --type uint8";
    ASSERT_EQ(
        runCli("hybon build " + raw + " --brick 16 --codec none -o " + dir.file("u.hybon"), dir)
            .exitCode,
        0);
    RunResult info = runCli("info " + dir.file("u.hybon") + " --json", dir);
    ASSERT_EQ(info.exitCode, 0) << info.err;
    const auto j = nlohmann::json::parse(info.out);
    EXPECT_EQ(j["sample_types"]["level0"], "uint8");
    EXPECT_FALSE(j["sample_types"].contains("level0_scale"));
    // Level 0 with its overlap as uint8, the coarse levels (about 1/7) as 6 bytes a voxel.
    const uint64_t level0 = j["per_level"][0]["bytes"].get<uint64_t>();
    EXPECT_LT(level0, uint64_t(1.25 * double(d.count())));
    EXPECT_GE(level0, uint64_t(d.count()));
    RunResult text = runCli("info " + dir.file("u.hybon"), dir);
    EXPECT_NE(text.out.find("level 0 uint8"), std::string::npos) << text.out;
    ASSERT_EQ(runCli("hybon extract " + dir.file("u.hybon") + " -o " + dir.file("x"), dir).exitCode,
              0);
    auto back = io::openVolume(dir.file("x_mu.nrrd"));
    ASSERT_TRUE(back.ok()) << back.status().toString();
    std::vector<float> got(v.size());
    ASSERT_TRUE((*back)->readSlab(0, d.z, got.data()).ok());
    for (size_t i = 0; i < v.size(); ++i) ASSERT_EQ(got[i], float(v[i])) << i;
}

// A float64 or int64 input keeps its own samples at level 0 (store version 4): info names the
// type and the input's bytes in it, `extract --native` writes them back bit for bit in a NRRD of
// that type (read again by our own reader), and --native refuses another level.
TEST(HybonCli, WideInputsKeepTheirOwnSamplesAndExtractNativeGivesThemBack) {
    TempDir dir;
    const Dims3 d{30, 21, 17};
    for (const char* type : {"float64", "int64"}) {
        SCOPED_TRACE(type);
        std::vector<uint8_t> bytes(size_t(d.count()) * 8);
        for (size_t i = 0; i < size_t(d.count()); ++i) {
            const double t = std::sin(0.2 * double(i % 30)) + 1e-11 * double(i);
            if (std::string(type) == "float64") {
                std::memcpy(bytes.data() + 8 * i, &t, 8);
            } else {
                const int64_t v = int64_t(t * 1e15) + (int64_t(1) << 52);
                std::memcpy(bytes.data() + 8 * i, &v, 8);
            }
        }
        {
            std::ofstream f(dir.file("w.raw"), std::ios::binary);
            f.write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size()));
        }
        const std::string raw = dir.file("w.raw") + " --dims 30,21,17 --type " + type;
        ASSERT_EQ(
            runCli("hybon build " + raw + " --brick 16 -o " + dir.file("w.hybon"), dir).exitCode,
            0);
        RunResult info = runCli("info " + dir.file("w.hybon") + " --json", dir);
        ASSERT_EQ(info.exitCode, 0) << info.err;
        const auto j = nlohmann::json::parse(info.out);
        EXPECT_EQ(j["version"], io::kHybonVersion);
        EXPECT_EQ(j["sample_types"]["level0"], type);
        EXPECT_EQ(j["bytes"]["input_level0_type"].get<double>(), 8.0 * double(d.count()));
        RunResult text = runCli("info " + dir.file("w.hybon"), dir);
        EXPECT_NE(text.out.find(std::string("of its ") + type + " samples"), std::string::npos)
            << text.out;
        RunResult ex =
            runCli("hybon extract " + dir.file("w.hybon") + " --native -o " + dir.file("n"), dir);
        ASSERT_EQ(ex.exitCode, 0) << ex.err;
        auto back = io::openVolume(dir.file("n_mu.nrrd"));
        ASSERT_TRUE(back.ok()) << back.status().toString();
        EXPECT_EQ(scalarTypeName((*back)->info().type), std::string(type));
        std::vector<uint8_t> got(bytes.size());
        ASSERT_TRUE((*back)->readSlabNative(0, d.z, got.data()).ok());
        EXPECT_EQ(got, bytes);
        // OME-Zarr export takes the store as the float32 the engine reads.
        RunResult exp = runCli("export " + dir.file("w.hybon") + " -o " + dir.file("w.zarr"), dir);
        EXPECT_EQ(exp.exitCode, 0) << exp.err;
        expectOneLineError(runCli("hybon extract " + dir.file("w.hybon") +
                                      " --native --level 1 -o " + dir.file("m"),
                                  dir),
                           "--level 0");
    }
}

TEST(HybonCli, AStoreOfAnotherVersionIsOneClearLine) {
    TempDir dir;
    const Dims3 d{9, 8, 7};
    std::vector<float> v(size_t(d.count()), 2.0f);
    ASSERT_TRUE(io::writeNrrd(dir.file("s.nrrd"), d, v.data()).ok());
    ASSERT_EQ(
        runCli("hybon build " + dir.file("s.nrrd") + " -o " + dir.file("s.hybon"), dir).exitCode,
        0);
    std::string bytes = readFile(dir.file("s.hybon"));
    const uint32_t future = io::kHybonVersion + 1;
    std::memcpy(&bytes[8], &future, 4);  // the version field (docs/FORMATS.md)
    {
        std::ofstream f(dir.file("f.hybon"), std::ios::binary);
        f.write(bytes.data(), std::streamsize(bytes.size()));
    }
    RunResult r = runCli("info " + dir.file("f.hybon"), dir);
    expectOneLineError(r, "version " + std::to_string(future));
    EXPECT_NE(r.err.find("versions 1 to " + std::to_string(io::kHybonVersion)), std::string::npos)
        << r.err;
}

}  // namespace
}  // namespace vs::test
