// Shared struct layout: host static_asserts are in the header; here the device reports its own
// sizeof/offsetof and echoes a by-value struct argument (NanoVDB's validate_strides).
#include <gtest/gtest.h>

#include <cstddef>
#include <cstring>
#include <vector>

#include "cl_test_env.h"
#include "volstream/cl/buffer.h"
#include "volstream/cl/launch.h"
#include "volstream/kernels/shared/brick_stats.h"

namespace vs {
namespace {

std::vector<uint32_t> hostLayout() {
    std::vector<uint32_t> v;
#define VS_HOST_OFFSET(T, m) v.push_back(static_cast<uint32_t>(offsetof(T, m)));
    v.push_back(sizeof(VsBrickStatsParams));
    VS_BRICK_STATS_PARAMS_FIELDS(VS_HOST_OFFSET)
    v.push_back(sizeof(VsBrickStatsRecord));
    VS_BRICK_STATS_RECORD_FIELDS(VS_HOST_OFFSET)
#undef VS_HOST_OFFSET
    return v;
}

TEST(LayoutTest, DeviceSizesAndOffsetsMatchTheHost) {
    VS_REQUIRE_CL(ctx);
    const std::vector<uint32_t> host = hostLayout();
    ASSERT_EQ(host.size(), 18u);  // 12 + 4 fields plus two sizes
    auto out = ClBuffer::create(ctx, 64 * sizeof(uint32_t));
    ASSERT_TRUE(out.ok());
    ASSERT_TRUE(out->fill(0xff).ok());
    Status s =
        launch(ctx, KernelName{"layout_check", "vs_layout_check"}, NDRange(1), NDRange(), *out);
    ASSERT_TRUE(s.ok()) << s.toString();
    std::vector<uint32_t> dev(64);
    ASSERT_TRUE(out->download(dev.data(), dev.size() * 4).ok());
    for (size_t i = 0; i < host.size(); ++i) EXPECT_EQ(dev[i], host[i]) << "entry " << i;
    EXPECT_EQ(dev[host.size()], 0xffffffffu);  // wrote exactly the expected entries
}

TEST(LayoutTest, ByValueStructArgumentArrivesIntact) {
    VS_REQUIRE_CL(ctx);
    VsBrickStatsParams p;
    static_assert(sizeof(p) % 4 == 0);
    uint32_t words[sizeof(p) / 4];
    for (size_t i = 0; i < sizeof(p) / 4; ++i) words[i] = 0x01020304u * uint32_t(i + 1) + 17u;
    std::memcpy(&p, words, sizeof(p));
    auto out = ClBuffer::create(ctx, sizeof(p));
    ASSERT_TRUE(out.ok());
    Status s = launch(ctx, KernelName{"layout_check", "vs_layout_echo_brick_stats_params"},
                      NDRange(1), NDRange(), p, *out);
    ASSERT_TRUE(s.ok()) << s.toString();
    uint32_t back[sizeof(p) / 4];
    ASSERT_TRUE(out->download(back, sizeof(back)).ok());
    for (size_t i = 0; i < sizeof(p) / 4; ++i) EXPECT_EQ(back[i], words[i]) << "word " << i;
}

}  // namespace
}  // namespace vs
