// `volstream export STORE.hybon -o OUT.zarr` as a user runs it: the export read back by zarr-python
// (tests/apps/read_zarr_export.py) equals `hybon extract` at every level, μ and σ, with NGFF 0.4
// scale and translation; volstream's own Zarr reader opens it too; bad targets are one line.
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
#include "volstream/io/volume_source.h"
#include "volstream/io/volume_writer.h"

namespace vs::test {
namespace {

namespace fs = std::filesystem;

constexpr const char* kPython = "/usr/bin/python3";

std::vector<float> readNrrdLevel(const std::string& path, Dims3& dims) {
    auto src = io::openVolume(path);
    EXPECT_TRUE(src.ok()) << src.status().message();
    if (!src.ok()) return {};
    dims = (*src)->info().dims;
    std::vector<float> v(static_cast<size_t>(dims.count()));
    EXPECT_TRUE((*src)->readSlab(0, dims.z, v.data()).ok());
    return v;
}

// Equal as stored: the same bits, so NaN background matches NaN background.
size_t differing(const std::vector<float>& a, const std::string& rawFile) {
    const std::string b = readFile(rawFile);
    if (b.size() != a.size() * 4) return std::max<size_t>(1, a.size());
    size_t bad = 0;
    for (size_t i = 0; i < a.size(); ++i) {
        float y;
        std::memcpy(&y, b.data() + 4 * i, 4);
        const bool same = (std::isnan(a[i]) && std::isnan(y)) || a[i] == y;
        bad += !same;
    }
    return bad;
}

/// Runs tests/apps/read_zarr_export.py on `out` into `dir` (its output in py.txt): the exit
/// status, 3 when zarr-python cannot be imported.
int readWithZarrPython(const std::string& out, const TempDir& dir) {
    const fs::path script = sourceDir() / "tests" / "apps" / "read_zarr_export.py";
    const std::string cmd = std::string(kPython) + " '" + script.string() + "' '" + out + "' '" +
                            dir.path().string() + "' > '" + dir.file("py.txt") + "' 2>&1";
    const int rc = std::system(cmd.c_str());
    return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

TEST(ExportCli, OmeZarrMatchesHybonExtractAtEveryLevel) {
    TempDir dir;
    const Dims3 d{19, 13, 9};
    std::mt19937 rng(5);
    std::uniform_real_distribution<float> u(-3.0f, 8.0f);
    std::vector<float> v(size_t(d.count()));
    for (float& x : v) x = u(rng);
    for (int64_t z = 0; z < d.z; ++z)  // a background corner: NaN at every level
        for (int64_t y = 0; y < 8; ++y)
            for (int64_t x = 0; x < 8; ++x)
                v[size_t((z * d.y + y) * d.x + x)] = std::numeric_limits<float>::quiet_NaN();
    io::NrrdWriteOptions w;
    w.spacing = {0.5, 0.75, 2.0};
    w.origin = {1.0, -2.0, 3.5};
    ASSERT_TRUE(io::writeNrrd(dir.file("in.nrrd"), d, v.data(), w).ok());
    const std::string store = dir.file("s.hybon"), out = dir.file("out.zarr");
    RunResult b = runCli("hybon build " + dir.file("in.nrrd") + " -o " + store + " --brick 8", dir);
    ASSERT_EQ(b.exitCode, 0) << b.err;
    RunResult e = runCli("export " + store + " -o " + out, dir);
    ASSERT_EQ(e.exitCode, 0) << e.err;
    EXPECT_NE(e.out.find("OME-Zarr"), std::string::npos) << e.out;
    // Exporting again replaces the store; nothing is left beside it.
    ASSERT_EQ(runCli("export " + store + " -o " + out, dir).exitCode, 0);
    for (const auto& entry : fs::directory_iterator(dir.path()))
        EXPECT_EQ(entry.path().filename().string().find(".tmp-"), std::string::npos)
            << entry.path();

    // volstream's own reader: the root opens at level 0, --array picks sigma or a level.
    io::OpenOptions o;
    auto mu0 = io::openVolume(out, o);
    ASSERT_TRUE(mu0.ok()) << mu0.status().message();
    EXPECT_EQ((*mu0)->info().dims, d);
    for (int i = 0; i < 3; ++i) {
        EXPECT_DOUBLE_EQ((*mu0)->info().spacing[i], w.spacing[i]);
        EXPECT_DOUBLE_EQ((*mu0)->info().origin[i], w.origin[i]);
    }
    o.arrayName = "sigma";
    auto sigma0 = io::openVolume(out, o);
    ASSERT_TRUE(sigma0.ok()) << sigma0.status().message();
    EXPECT_EQ((*sigma0)->info().arrayName, "sigma/0");
    o.arrayName = "1";
    auto mu1 = io::openVolume(out, o);
    ASSERT_TRUE(mu1.ok()) << mu1.status().message();
    EXPECT_EQ((*mu1)->info().dims, (Dims3{10, 7, 5}));

    // And every command that takes a volume: info reads the export's sigma level 0.
    RunResult info = runCli("info " + out + " --array sigma --json", dir);
    ASSERT_EQ(info.exitCode, 0) << info.err;
    EXPECT_NE(info.out.find("zarr"), std::string::npos) << info.out;

    if (!fs::exists(kPython)) GTEST_SKIP() << kPython << " not found";
    const int status = readWithZarrPython(out, dir);
    if (status == 3) GTEST_SKIP() << "python3-zarr not importable by " << kPython;
    ASSERT_EQ(status, 0) << readFile(dir.file("py.txt"));
    const nlohmann::json s = nlohmann::json::parse(readFile(dir.file("summary.json")));
    const size_t levels = s["mu"]["levels"].size();
    EXPECT_EQ(levels, 6u);  // x: 19, 10, 5, 3, 2, 1 (until every axis is 1)
    for (const char* group : {"mu", "sigma"}) {
        EXPECT_EQ(s[group]["version"], "0.4");
        ASSERT_EQ(s[group]["axes"].size(), 3u);
        EXPECT_EQ(s[group]["axes"][0]["name"], "z");
        EXPECT_EQ(s[group]["axes"][2]["name"], "x");
        ASSERT_EQ(s[group]["levels"].size(), levels);
    }
    for (size_t l = 0; l < levels; ++l) {
        SCOPED_TRACE("level " + std::to_string(l));
        const std::string prefix = dir.file("x" + std::to_string(l));
        RunResult x = runCli(
            "hybon extract " + store + " --level " + std::to_string(l) + " -o " + prefix, dir);
        ASSERT_EQ(x.exitCode, 0) << x.err;
        Dims3 ld;
        const std::vector<float> mu = readNrrdLevel(prefix + "_mu.nrrd", ld);
        const std::vector<float> sigma = readNrrdLevel(prefix + "_sigma.nrrd", ld);
        EXPECT_EQ(differing(mu, dir.file("mu_" + std::to_string(l) + ".bin")), 0u);
        EXPECT_EQ(differing(sigma, dir.file("sigma_" + std::to_string(l) + ".bin")), 0u);
        for (const char* group : {"mu", "sigma"}) {
            const nlohmann::json& a = s[group]["levels"][l];
            EXPECT_EQ(a["path"], std::to_string(l));
            EXPECT_EQ(a["shape"], nlohmann::json({ld.z, ld.y, ld.x}));
            EXPECT_EQ(a["chunks"], nlohmann::json({8, 8, 8}));
            EXPECT_EQ(a["dtype"], "<f4");
            EXPECT_EQ(a["compressor"]["id"], "blosc");
            EXPECT_EQ(a["separator"], "/");
            EXPECT_TRUE(a["fill_nan"].get<bool>());
            const double f = std::ldexp(1.0, static_cast<int>(l));
            const nlohmann::json& t = a["transforms"];
            ASSERT_EQ(t.size(), 2u);
            EXPECT_EQ(t[0]["type"], "scale");
            EXPECT_EQ(t[1]["type"], "translation");
            for (int i = 0; i < 3; ++i) {  // zarr axes z, y, x
                const int ax = 2 - i;
                EXPECT_DOUBLE_EQ(t[0]["scale"][i].get<double>(), w.spacing[ax] * f);
                EXPECT_DOUBLE_EQ(t[1]["translation"][i].get<double>(),
                                 w.origin[ax] + 0.5 * (f - 1.0) * w.spacing[ax]);
            }
        }
    }
}

// A uint8 store exports level 0 as uint8 (background as the fill_value, the background value
// itself) and its coarser levels and σ as float32; zarr-python reads the same samples.
TEST(ExportCli, AnIntegerLevelZeroKeepsItsType) {
    TempDir dir;
    const Dims3 d{20, 17, 11};
    std::vector<uint8_t> v(size_t(d.count()));
    for (size_t i = 0; i < v.size(); ++i) v[i] = uint8_t(i % 7 == 0 ? 0 : 1 + (i * 13) % 254);
    {
        std::ofstream f(dir.file("v.raw"), std::ios::binary);
        f.write(reinterpret_cast<const char*>(v.data()), std::streamsize(v.size()));
    }
    const std::string store = dir.file("u.hybon"), out = dir.file("u.zarr");
    RunResult b = runCli("hybon build " + dir.file("v.raw") +
                             " --dims 20,17,11 --type uint8 --background 0 --brick 8 -o " + store,
                         dir);
    ASSERT_EQ(b.exitCode, 0) << b.err;
    RunResult e = runCli("export " + store + " -o " + out, dir);
    ASSERT_EQ(e.exitCode, 0) << e.err;
    const nlohmann::json z0 = nlohmann::json::parse(readFile(out + "/0/.zarray"));
    EXPECT_EQ(z0["dtype"], "|u1");
    EXPECT_EQ(z0["fill_value"], 0);
    EXPECT_EQ(nlohmann::json::parse(readFile(out + "/1/.zarray"))["dtype"], "<f4");
    EXPECT_EQ(nlohmann::json::parse(readFile(out + "/sigma/0/.zarray"))["dtype"], "<f4");
    // volstream's own Zarr reader gets the input back, background included (as 0).
    auto mu0 = io::openVolume(out);
    ASSERT_TRUE(mu0.ok()) << mu0.status().message();
    EXPECT_EQ((*mu0)->info().type, ScalarType::kUInt8);
    std::vector<uint8_t> got(v.size());
    ASSERT_TRUE((*mu0)->readSlabNative(0, d.z, got.data()).ok());
    EXPECT_EQ(got, v);

    if (!fs::exists(kPython)) GTEST_SKIP() << kPython << " not found";
    const int status = readWithZarrPython(out, dir);
    if (status == 3) GTEST_SKIP() << "python3-zarr not importable by " << kPython;
    ASSERT_EQ(status, 0) << readFile(dir.file("py.txt"));
    const nlohmann::json s = nlohmann::json::parse(readFile(dir.file("summary.json")));
    EXPECT_EQ(s["mu"]["levels"][0]["dtype"], "|u1");
    std::vector<float> want(v.begin(), v.end());
    EXPECT_EQ(differing(want, dir.file("mu_0.bin")), 0u);
}

TEST(ExportCli, RefusesToReplaceWhatIsNotAZarrStore) {
    TempDir dir;
    const Dims3 d{6, 5, 4};
    std::vector<float> v(size_t(d.count()), 1.0f);
    ASSERT_TRUE(io::writeNrrd(dir.file("in.nrrd"), d, v.data()).ok());
    ASSERT_EQ(
        runCli("hybon build " + dir.file("in.nrrd") + " -o " + dir.file("s.hybon"), dir).exitCode,
        0);
    writeFile(dir.file("keep.zarr"), std::string("precious"));
    RunResult r = runCli("export " + dir.file("s.hybon") + " -o " + dir.file("keep.zarr"), dir);
    expectOneLineError(r, "not a Zarr store");
    EXPECT_EQ(readFile(dir.file("keep.zarr")), "precious");
    expectOneLineError(
        runCli("export " + dir.file("none.hybon") + " -o " + dir.file("o.zarr"), dir),
        "none.hybon");
    EXPECT_FALSE(fs::exists(dir.file("o.zarr")));
}

}  // namespace
}  // namespace vs::test
