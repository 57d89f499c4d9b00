// Tests of the OME-Zarr writer on its own: levels are asked for one layer of chunks at a time,
// in order (so an export holds one layer, not a level), and a failing layer leaves nothing.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <utility>
#include <vector>

#include "support/test_support.h"
#include "volstream/io/ome_zarr.h"
#include "volstream/io/volume_source.h"

namespace vs::io {
namespace {

namespace fs = std::filesystem;

float sample(uint32_t level, int64_t x, int64_t y, int64_t z) {
    return float(level * 1000 + z * 100 + y * 10 + x);
}

TEST(OmeZarrWriter, AsksForOneLayerOfChunksAtATimeInOrder) {
    test::TempDir dir;
    const std::vector<Dims3> dims = {{9, 7, 11}, {5, 4, 6}};
    OmeZarrOptions o;
    o.chunk = 4;
    std::vector<std::pair<uint32_t, int64_t>> asked;
    const std::string out = dir.file("o.zarr");
    const Status s = writeOmeZarr(
        out, dims,
        [&](uint32_t l, int64_t z0, int64_t nz) -> Result<OmeZarrSlab> {
            asked.emplace_back(l, z0);
            EXPECT_EQ(nz, std::min<int64_t>(4, dims[l].z - z0));
            OmeZarrSlab slab;
            const Dims3 d = dims[l];
            for (int64_t z = z0; z < z0 + nz; ++z)
                for (int64_t y = 0; y < d.y; ++y)
                    for (int64_t x = 0; x < d.x; ++x) {
                        slab.mu.push_back(sample(l, x, y, z));
                        slab.sigma.push_back(0.5f * sample(l, x, y, z));
                    }
            return slab;
        },
        o);
    ASSERT_TRUE(s.ok()) << s.toString();
    const std::vector<std::pair<uint32_t, int64_t>> expected = {
        {0, 0}, {0, 4}, {0, 8}, {1, 0}, {1, 4}};
    EXPECT_EQ(asked, expected);
    // Read back through volstream's Zarr reader, level by level, μ and σ.
    for (uint32_t l = 0; l < 2; ++l)
        for (const char* group : {"", "sigma/"}) {
            OpenOptions oo;
            oo.arrayName = group + std::to_string(l);
            auto src = openVolume(out, oo);
            ASSERT_TRUE(src.ok()) << src.status().toString();
            const Dims3 d = dims[l];
            ASSERT_EQ((*src)->info().dims, d);
            std::vector<float> v(size_t(d.count()));
            ASSERT_TRUE((*src)->readSlab(0, d.z, v.data()).ok());
            const float f = *group ? 0.5f : 1.0f;
            size_t bad = 0;
            for (int64_t z = 0; z < d.z; ++z)
                for (int64_t y = 0; y < d.y; ++y)
                    for (int64_t x = 0; x < d.x; ++x)
                        bad += v[size_t((z * d.y + y) * d.x + x)] != f * sample(l, x, y, z);
            EXPECT_EQ(bad, 0u) << oo.arrayName;
        }
}

TEST(OmeZarrWriter, AFailingLayerLeavesNothingAndKeepsTheOldExport) {
    test::TempDir dir;
    const std::vector<Dims3> dims = {{6, 6, 10}, {3, 3, 5}};
    OmeZarrOptions o;
    o.chunk = 4;
    auto fill = [&](uint32_t l, int64_t, int64_t nz) -> Result<OmeZarrSlab> {
        OmeZarrSlab slab;
        slab.mu.assign(size_t(dims[l].x * dims[l].y * nz), 1.0f);
        slab.sigma.assign(slab.mu.size(), 0.0f);
        return slab;
    };
    const std::string out = dir.file("o.zarr");
    ASSERT_TRUE(writeOmeZarr(out, dims, fill, o).ok());
    const std::string before = test::readFile(out + "/0/.zarray");

    for (int failAt = 0; failAt < 5; ++failAt) {
        SCOPED_TRACE(failAt);
        int calls = 0;
        const Status s = writeOmeZarr(
            out, {{6, 6, 10}, {3, 3, 5}},
            [&](uint32_t l, int64_t z0, int64_t nz) -> Result<OmeZarrSlab> {
                if (calls++ == failAt)
                    return ioError("brick layer " + std::to_string(z0) + " lost");
                // A wrong sample count is the writer's to refuse, not to write.
                if (failAt == 4) return OmeZarrSlab{std::vector<float>(3), std::vector<float>(3)};
                return fill(l, z0, nz);
            },
            o);
        EXPECT_FALSE(s.ok());
        // The old export is untouched and nothing was left beside it.
        EXPECT_EQ(test::readFile(out + "/0/.zarray"), before);
        std::vector<std::string> names;
        for (const auto& e : fs::directory_iterator(dir.path()))
            names.push_back(e.path().filename().string());
        EXPECT_EQ(names, std::vector<std::string>{"o.zarr"});
    }
    const Status empty = writeOmeZarr(dir.file("e.zarr"), {}, fill, o);
    EXPECT_EQ(empty.code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace vs::io
