// Real-data walk: every dataset in ../shared/data is opened through the public readers and its
// shape, type and value range compared with its dataset.json; series are checked step by step.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

#include "support/test_support.h"
#include "volstream/io/series.h"
#include "volstream/io/volume_source.h"

namespace vs::io {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct Range {
    double min = std::numeric_limits<double>::infinity();
    double max = -std::numeric_limits<double>::infinity();
    void add(const Range& r) {
        min = std::min(min, r.min);
        max = std::max(max, r.max);
    }
};

/// Min/max of the finite samples (after scale/offset), read in slabs of about 4 M voxels.
Result<Range> scanRange(VolumeSource& src) {
    const Dims3 d = src.info().dims;
    const int64_t group = std::max<int64_t>(1, (int64_t(4) << 20) / d.sliceCount());
    std::vector<double> buf(static_cast<size_t>(std::min(group, d.z) * d.sliceCount()));
    Range r;
    for (int64_t z = 0; z < d.z; z += group) {
        const int64_t nz = std::min(group, d.z - z);
        VS_RETURN_IF_ERROR(src.readSlab(z, nz, buf.data()));
        for (int64_t i = 0; i < nz * d.sliceCount(); ++i) {
            const double v = buf[static_cast<size_t>(i)];
            if (!std::isfinite(v)) continue;
            r.min = std::min(r.min, v);
            r.max = std::max(r.max, v);
        }
    }
    return r;
}

std::string lower(std::string s) {
    for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

bool endsWith(const std::string& s, const std::string& suffix) {
    return s.size() >= suffix.size() &&
           s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

bool isReadableVolume(const std::string& name) {
    const std::string n = lower(name);
    for (const char* ext :
         {".nrrd", ".nhdr", ".nii", ".nii.gz", ".vti", ".mha", ".mhd", ".vtk", ".slc"})
        if (endsWith(n, ext)) return true;
    return false;
}

/// Files of several variables, which a walk that takes "the only 3D array" cannot check: each
/// has a test of its own, named here for the summary line.
const char* checkedElsewhere(const std::string& name) {
    const std::string n = lower(name);
    if (endsWith(n, ".nc"))
        return "NetCDF, every variable in ArrayFormats.WrfFileMatchesItsSidecar";
    return nullptr;
}

std::vector<int64_t> jsonDims(const json& meta) {
    std::vector<int64_t> dims;
    for (const char* key : {"dims_xyz", "shape"})
        if (meta.contains(key))
            for (const auto& v : meta[key]) dims.push_back(v.get<int64_t>());
    return dims;
}

std::string jsonType(const json& meta) {
    for (const char* key : {"dtype", "dtype_on_disk"})
        if (meta.contains(key)) return meta[key].get<std::string>();
    return {};
}

/// Tolerance for comparing a stored statistic: 1e-6 of the larger magnitude of the range.
double tolerance(double a, double b) { return 1e-6 * std::max({std::abs(a), std::abs(b), 1e-30}); }

struct Walk {
    int datasets = 0;
    int volumes = 0;
    int series = 0;
    int64_t steps = 0;
    int rangesChecked = 0;
    std::vector<std::string> elsewhere;
    std::map<std::string, int64_t> seriesSteps;  // dataset/member -> steps checked
};

/// Checks one volume's header against the json; returns its range (or an error).
Result<Range> checkVolume(VolumeSource& src, const json& meta, const std::string& what) {
    const std::vector<int64_t> dims = jsonDims(meta);
    EXPECT_GE(dims.size(), 3u) << what << ": dataset.json has no dims_xyz/shape";
    if (dims.size() >= 3) {
        EXPECT_EQ(src.info().dims, (Dims3{dims[0], dims[1], dims[2]})) << what;
    }
    const std::string type = jsonType(meta);
    const std::optional<ScalarType> want = parseScalarType(type);
    EXPECT_TRUE(want.has_value()) << what << ": unknown dtype \"" << type << "\"";
    if (want) {
        EXPECT_EQ(scalarTypeName(src.info().type), std::string(scalarTypeName(*want))) << what;
    }
    return scanRange(src);
}

void expectRange(const Range& got, const json& stats, const std::string& what, Walk& walk) {
    const double lo = stats.at("global_min").get<double>(),
                 hi = stats.at("global_max").get<double>();
    EXPECT_NEAR(got.min, lo, tolerance(lo, hi)) << what << " min";
    EXPECT_NEAR(got.max, hi, tolerance(lo, hi)) << what << " max";
    ++walk.rangesChecked;
}

void expectValueStats(const Range& got, const json& meta, const std::string& what, Walk& walk) {
    if (!meta.contains("value_stats")) return;
    const json& vs = meta["value_stats"];
    expectRange(got, json{{"global_min", vs.at("min")}, {"global_max", vs.at("max")}}, what, walk);
}

/// temporal_coherence holds global_min/max itself or in named sub-objects (all_voxels, ...).
void expectTemporalRange(const Range& got, const json& meta, const std::string& what, Walk& walk) {
    if (!meta.contains("temporal_coherence")) return;
    const json& tc = meta["temporal_coherence"];
    if (tc.contains("global_min")) expectRange(got, tc, what + " temporal_coherence", walk);
    for (const auto& [key, sub] : tc.items())
        if (sub.is_object() && sub.contains("global_min"))
            expectRange(got, sub, what + " temporal_coherence." + key, walk);
}

/// Opens SPEC as a series and checks every step; returns the range over all steps.
Range checkSeries(const std::string& spec, const json& meta, int64_t expectSteps,
                  const std::string& what, Walk& walk) {
    Range all;
    auto series = Series::open(spec);
    EXPECT_TRUE(series.ok()) << what << ": " << series.status().toString();
    if (!series.ok()) return all;
    EXPECT_EQ(series->steps(), expectSteps) << what;
    for (int64_t t = 0; t < series->steps(); ++t) {
        auto step = series->openStep(t);
        EXPECT_TRUE(step.ok()) << what << " step " << t << ": " << step.status().toString();
        if (!step.ok()) continue;
        auto r = checkVolume(**step, meta, what + " step " + std::to_string(t));
        EXPECT_TRUE(r.ok()) << what << " step " << t << ": " << r.status().toString();
        if (r.ok()) all.add(*r);
    }
    ++walk.series;
    walk.steps += series->steps();
    walk.seriesSteps[what] = series->steps();
    return all;
}

/// Checks the files of one dataset (or one member of a multi-member dataset).
void checkEntry(const fs::path& root, const fs::path& dir, const json& meta,
                const std::vector<std::string>& files, const std::string& what, Walk& walk) {
    SCOPED_TRACE(what);
    std::vector<std::string> volumes;
    std::vector<std::string> raws;
    const std::string format = lower(meta.value("format", std::string()));
    for (const std::string& f : files) {
        const std::string name = fs::path(f).filename().string();
        if (isReadableVolume(name)) {
            volumes.push_back((root / f).string());
        } else if (const char* test = checkedElsewhere(name)) {
            walk.elsewhere.push_back(what + " (" + test + ")");
        } else if (format.rfind("raw", 0) == 0 && endsWith(lower(name), ".bov")) {
            raws.push_back((root / f).string());  // headerless raw despite the .bov name
        }
        // Anything else (data.csv, the slices behind an .nhdr) is a companion file.
    }
    const std::vector<int64_t> dims = jsonDims(meta);

    for (const std::string& path : raws) {
        OpenOptions o;
        o.raw = true;
        ASSERT_GE(dims.size(), 3u);
        o.rawDims = {dims[0], dims[1], dims[2]};
        const auto type = parseScalarType(jsonType(meta));
        ASSERT_TRUE(type.has_value());
        o.rawType = *type;
        o.rawEndian = meta.value("endianness", "little") == "big" ? Endian::kBig : Endian::kLittle;
        auto src = openVolume(path, o);
        ASSERT_TRUE(src.ok()) << src.status().toString();
        EXPECT_EQ((*src)->info().format, "raw");
        auto r = checkVolume(**src, meta, what);
        ASSERT_TRUE(r.ok()) << r.status().toString();
        expectValueStats(*r, meta, what, walk);
        ++walk.volumes;
    }

    if (volumes.size() > 1) {
        // One file per step: the folder is the series.
        const int64_t steps = meta.value("n_timesteps", static_cast<int64_t>(volumes.size()));
        EXPECT_EQ(steps, static_cast<int64_t>(volumes.size()));
        const Range r = checkSeries(dir.string(), meta, steps, what, walk);
        expectValueStats(r, meta, what, walk);
        expectTemporalRange(r, meta, what, walk);
        return;
    }
    for (const std::string& path : volumes) {
        if (dims.size() >= 4 && dims[3] > 1) {
            // A 4D file: every step through Series, the range over all of them.
            const Range r = checkSeries(path, meta, dims[3], what, walk);
            expectValueStats(r, meta, what, walk);
            expectTemporalRange(r, meta, what, walk);
            continue;
        }
        auto src = openVolume(path);
        ASSERT_TRUE(src.ok()) << src.status().toString();
        auto r = checkVolume(**src, meta, what);
        ASSERT_TRUE(r.ok()) << r.status().toString();
        expectValueStats(*r, meta, what, walk);
        ++walk.volumes;
    }
}

std::vector<std::string> fileList(const json& meta) {
    std::vector<std::string> files;
    if (meta.contains("files"))
        for (const auto& f : meta["files"]) files.push_back(f.at("file").get<std::string>());
    return files;
}

TEST(SharedData, EveryDatasetMatchesItsJson) {
    VS_REQUIRE_SHARED_DATA(root);
    std::vector<fs::path> dirs;
    for (const auto& e : fs::directory_iterator(root))
        if (e.is_directory() && fs::exists(e.path() / "dataset.json")) dirs.push_back(e.path());
    std::sort(dirs.begin(), dirs.end());
    ASSERT_FALSE(dirs.empty()) << root << " holds no dataset folders";

    Walk walk;
    for (const fs::path& dir : dirs) {
        std::ifstream in(dir / "dataset.json");
        json meta;
        try {
            meta = json::parse(in);
        } catch (const std::exception& e) {
            ADD_FAILURE() << dir << "/dataset.json: " << e.what();
            continue;
        }
        ++walk.datasets;
        const std::string name = dir.filename().string();
        if (meta.contains("members")) {
            for (const auto& [member, sub] : meta["members"].items())
                checkEntry(root, dir, sub, fileList(sub), name + "/" + member, walk);
        } else {
            checkEntry(root, dir, meta, fileList(meta), name, walk);
        }
    }

    // The time-varying sets must have been walked as series of the expected length.
    const std::map<std::string, int64_t> expected = {{"ttk_viscous_fingers_run01", 99},
                                                     {"ttk_isabel_velmag", 12},
                                                     {"sct_spinal_fmri", 30},
                                                     {"nibabel_fmri_small/example4d.nii.gz", 2},
                                                     {"nibabel_fmri_small/functional.nii", 20}};
    for (const auto& [what, steps] : expected) {
        if (!fs::exists(root / fs::path(what).begin()->string())) continue;
        auto it = walk.seriesSteps.find(what);
        EXPECT_NE(it, walk.seriesSteps.end()) << what << " was not checked as a series";
        if (it != walk.seriesSteps.end()) {
            EXPECT_EQ(it->second, steps) << what;
        }
    }

    std::string elsewhere;
    for (const std::string& s : walk.elsewhere) elsewhere += (elsewhere.empty() ? "" : ", ") + s;
    std::cout << "[shared data] " << walk.datasets << " datasets: " << walk.volumes
              << " volumes and " << walk.series << " series (" << walk.steps
              << " steps) checked against dataset.json, " << walk.rangesChecked
              << " value ranges; checked by other tests: "
              << (elsewhere.empty() ? "none" : elsewhere) << std::endl;
    RecordProperty("checked_elsewhere", elsewhere);
}

}  // namespace
}  // namespace vs::io
