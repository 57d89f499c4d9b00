// Device selection: selector parsing and the choice rules (pure), and the real context's info.
#include <gtest/gtest.h>

#include <cstdlib>

#include "cl_test_env.h"
#include "support/test_support.h"
#include "volstream/cl/context.h"

namespace vs {
namespace {

std::vector<DeviceCandidate> sampleDevices() {
    return {
        {0, 0, "Portable Computing Language", "pthread-skylake-avx512", DeviceKind::kCpu},
        {1, 0, "NVIDIA CUDA", "NVIDIA H100 PCIe", DeviceKind::kGpu},
        {1, 1, "NVIDIA CUDA", "NVIDIA A100", DeviceKind::kGpu},
        {2, 0, "Xilinx", "fpga-u250", DeviceKind::kAccelerator},
    };
}

TEST(DeviceSelectorTest, ParsesAutoKindsIndicesAndNames) {
    auto a = parseDeviceSelector("  ");
    ASSERT_TRUE(a.ok());
    EXPECT_EQ(a->mode, DeviceSelector::Mode::kAuto);

    auto g = parseDeviceSelector("GPU");
    ASSERT_TRUE(g.ok());
    EXPECT_EQ(g->mode, DeviceSelector::Mode::kKind);
    EXPECT_EQ(g->kind, DeviceKind::kGpu);
    auto c = parseDeviceSelector(" cpu ");
    ASSERT_TRUE(c.ok());
    EXPECT_EQ(c->kind, DeviceKind::kCpu);

    auto i = parseDeviceSelector("1:0");
    ASSERT_TRUE(i.ok());
    EXPECT_EQ(i->mode, DeviceSelector::Mode::kIndex);
    EXPECT_EQ(i->platform, 1);
    EXPECT_EQ(i->device, 0);
    auto i2 = parseDeviceSelector("12:34");
    ASSERT_TRUE(i2.ok());
    EXPECT_EQ(i2->platform, 12);
    EXPECT_EQ(i2->device, 34);

    auto n = parseDeviceSelector("PThread");
    ASSERT_TRUE(n.ok());
    EXPECT_EQ(n->mode, DeviceSelector::Mode::kName);
    EXPECT_EQ(n->name, "pthread");
}

TEST(DeviceSelectorTest, RejectsMalformedIndices) {
    for (const char* bad : {"1:", ":0", "-1:0", "1:2:3", "1:-2", "+1:0"}) {
        auto r = parseDeviceSelector(bad);
        ASSERT_FALSE(r.ok()) << bad;
        EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << bad;
        EXPECT_NE(r.status().message().find("VOLSTREAM_CL_DEVICE"), std::string::npos);
    }
}

size_t choose(const std::vector<DeviceCandidate>& d, const char* text) {
    auto sel = parseDeviceSelector(text);
    EXPECT_TRUE(sel.ok()) << text;
    auto r = chooseDevice(d, *sel);
    EXPECT_TRUE(r.ok()) << text << ": " << r.status().toString();
    return r.ok() ? *r : size_t(-1);
}

TEST(DeviceSelectorTest, AutoPrefersGpuThenCpuThenAny) {
    auto d = sampleDevices();
    EXPECT_EQ(choose(d, ""), 1u);  // the first GPU, though the CPU is enumerated first
    d.erase(d.begin() + 1, d.begin() + 3);
    EXPECT_EQ(choose(d, ""), 0u);  // no GPU: the CPU
    d.erase(d.begin());
    EXPECT_EQ(choose(d, ""), 0u);  // neither: whatever there is
}

TEST(DeviceSelectorTest, OverridesPickByKindIndexAndName) {
    auto d = sampleDevices();
    EXPECT_EQ(choose(d, "cpu"), 0u);
    EXPECT_EQ(choose(d, "gpu"), 1u);
    EXPECT_EQ(choose(d, "accelerator"), 3u);
    EXPECT_EQ(choose(d, "1:1"), 2u);
    EXPECT_EQ(choose(d, "0:0"), 0u);
    EXPECT_EQ(choose(d, "a100"), 2u);
    EXPECT_EQ(choose(d, "portable"), 0u);  // platform names match too
    EXPECT_EQ(choose(d, "nvidia"), 1u);    // several matches: enumeration order among GPUs
    EXPECT_EQ(choose(d, "u2"), 3u);
}

TEST(DeviceSelectorTest, NoMatchListsTheDevices) {
    auto d = sampleDevices();
    for (const char* text : {"3:0", "0:1", "radeon"}) {
        auto r = chooseDevice(d, *parseDeviceSelector(text));
        ASSERT_FALSE(r.ok()) << text;
        EXPECT_EQ(r.status().code(), StatusCode::kNotFound);
        EXPECT_NE(r.status().message().find("'NVIDIA A100' on 'NVIDIA CUDA'"), std::string::npos)
            << r.status().message();
    }
    d.erase(d.begin() + 1, d.end());
    auto r = chooseDevice(d, *parseDeviceSelector("gpu"));
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.status().message().find("'gpu' matches no OpenCL device"), std::string::npos);
    EXPECT_FALSE(chooseDevice({}, DeviceSelector{}).ok());
}

TEST(ClContextTest, ExposesDeviceInfo) {
    VS_REQUIRE_CL(ctx);
    const ClDeviceInfo& info = ctx.info();
    EXPECT_FALSE(info.deviceName.empty());
    EXPECT_FALSE(info.platformName.empty());
    EXPECT_FALSE(info.driverVersion.empty());
    EXPECT_EQ(info.openclVersion.rfind("OpenCL ", 0), 0u) << info.openclVersion;
    EXPECT_GE(info.openclCMajor * 10 + info.openclCMinor, 12);
    EXPECT_GT(info.maxWorkGroupSize, 0u);
    EXPECT_GT(info.globalMemBytes, 0u);
    EXPECT_GE(info.localMemBytes, 16u * 1024);  // the OpenCL 1.2 minimum
    EXPECT_LE(info.maxAllocBytes, info.globalMemBytes);
    std::string line = info.describe();
    EXPECT_NE(line.find(info.deviceName), std::string::npos);
    EXPECT_NE(line.find(info.driverVersion), std::string::npos);
    EXPECT_EQ(line.find('\n'), std::string::npos);
    EXPECT_NE(ctx.context(), nullptr);
    EXPECT_NE(ctx.queue(), nullptr);
}

TEST(ClContextTest, OptionsAndEnvironmentOverrideTheDevice) {
    VS_REQUIRE_CL(shared);
    const std::string index = std::to_string(shared.info().platformIndex) + ":" +
                              std::to_string(shared.info().deviceIndex);
    ClContextOptions byIndex;
    byIndex.device = index;
    auto a = ClContext::create(byIndex);
    ASSERT_TRUE(a.ok()) << a.status().toString();
    EXPECT_EQ((*a)->info().deviceName, shared.info().deviceName);

    // A case-flipped piece of the device name, through the environment.
    std::string piece = shared.info().deviceName.substr(0, 4);
    for (char& ch : piece)
        ch = std::isupper(static_cast<unsigned char>(ch)) ? std::tolower(ch) : std::toupper(ch);
    ::setenv("VOLSTREAM_CL_DEVICE", piece.c_str(), 1);
    auto b = ClContext::create();
    ::setenv("VOLSTREAM_CL_DEVICE", "no-such-device-anywhere", 1);
    auto c = ClContext::create();
    ::unsetenv("VOLSTREAM_CL_DEVICE");
    ASSERT_TRUE(b.ok()) << b.status().toString();
    EXPECT_EQ((*b)->info().deviceName, shared.info().deviceName);
    ASSERT_FALSE(c.ok());
    EXPECT_EQ(c.status().code(), StatusCode::kNotFound);
    EXPECT_NE(c.status().message().find(shared.info().deviceName), std::string::npos)
        << c.status().message();

    ClContextOptions bad;
    bad.device = "7:x";  // letters: a name, which matches nothing
    EXPECT_FALSE(ClContext::create(bad).ok());
    bad.device = "7:";
    auto d = ClContext::create(bad);
    ASSERT_FALSE(d.ok());
    EXPECT_EQ(d.status().code(), StatusCode::kInvalidArgument);
}

TEST(ClContextDeathTest, NoPlatformSaysWhichIcdToInstall) {
    // ocl-icd reads OCL_ICD_VENDORS once per process, so the check runs in a fresh one
    // ("threadsafe" death tests re-execute the binary) whose vendor directory is empty.
    GTEST_FLAG_SET(death_test_style, "threadsafe");
    test::TempDir empty;
    EXPECT_EXIT(
        {
            ::setenv("OCL_ICD_VENDORS", empty.path().c_str(), 1);
            auto r = ClContext::create();
            std::fprintf(stderr, "%s\n", r.status().toString().c_str());
            std::exit(r.ok() ? 0 : 3);
        },
        ::testing::ExitedWithCode(3), "OpenCL: no OpenCL platform found.*pocl-opencl-icd");
}

}  // namespace
}  // namespace vs
