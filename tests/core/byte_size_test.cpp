// The byte-size grammar every budget option shares.
#include "volstream/core/byte_size.h"

#include <gtest/gtest.h>

namespace vs {
namespace {

TEST(ByteSize, NumbersAndBinaryUnits) {
    EXPECT_EQ(*parseByteSize("4096", "x"), 4096u);
    EXPECT_EQ(*parseByteSize("512B", "x"), 512u);
    EXPECT_EQ(*parseByteSize("1K", "x"), 1024u);
    EXPECT_EQ(*parseByteSize("256M", "x"), uint64_t(256) << 20);
    EXPECT_EQ(*parseByteSize("256mib", "x"), uint64_t(256) << 20);
    EXPECT_EQ(*parseByteSize("1.5G", "x"), uint64_t(3) << 29);
    EXPECT_EQ(*parseByteSize("2GiB", "x"), uint64_t(2) << 30);
    EXPECT_EQ(*parseByteSize("1T", "x"), uint64_t(1) << 40);
}

TEST(ByteSize, BadSizesNameTheOption) {
    for (const char* bad : {"", "abc", "-1M", "0", "0.1", "nan", "inf", "12Q", " 5M", "1e30T"}) {
        SCOPED_TRACE(bad);
        Result<uint64_t> r = parseByteSize(bad, "--memory-budget");
        ASSERT_FALSE(r.ok());
        EXPECT_EQ(r.status().message().rfind("--memory-budget: ", 0), 0u) << r.status().message();
    }
}

TEST(ByteSize, FormatsWithTheUnitThatKeepsItSmall) {
    EXPECT_EQ(formatByteSize(512), "512 B");
    EXPECT_EQ(formatByteSize(uint64_t(256) << 20), "256.00 MiB");
    EXPECT_EQ(formatByteSize(uint64_t(3) << 29), "1.50 GiB");
}

}  // namespace
}  // namespace vs
