// Error reporting: CL error names, call-naming messages, build logs, launch and buffer misuse.
#include "volstream/cl/error.h"

#include <gtest/gtest.h>

#include "cl_test_env.h"
#include "volstream/cl/buffer.h"
#include "volstream/cl/launch.h"

namespace vs {
namespace {

TEST(ClErrorTest, NamesCodes) {
    EXPECT_STREQ(clErrorName(CL_SUCCESS), "CL_SUCCESS");
    EXPECT_STREQ(clErrorName(CL_OUT_OF_RESOURCES), "CL_OUT_OF_RESOURCES");
    EXPECT_STREQ(clErrorName(CL_INVALID_WORK_GROUP_SIZE), "CL_INVALID_WORK_GROUP_SIZE");
    EXPECT_STREQ(clErrorName(CL_BUILD_PROGRAM_FAILURE), "CL_BUILD_PROGRAM_FAILURE");
    EXPECT_STREQ(clErrorName(CL_INVALID_KERNEL_ARGS), "CL_INVALID_KERNEL_ARGS");
    EXPECT_STREQ(clErrorName(CL_INVALID_PROPERTY), "CL_INVALID_PROPERTY");
    EXPECT_STREQ(clErrorName(-1001), "CL_PLATFORM_NOT_FOUND_KHR");
    EXPECT_STREQ(clErrorName(-70), "CL_INVALID_DEVICE_QUEUE");  // 2.0, hidden by the 1.2 headers
    EXPECT_STREQ(clErrorName(-9999), "CL_UNKNOWN_ERROR");
    // Every code of the 1.2 range has a name.
    for (int code = -68; code <= -30; ++code) EXPECT_STRNE(clErrorName(code), "CL_UNKNOWN_ERROR");
    for (int code = -19; code <= 0; ++code) EXPECT_STRNE(clErrorName(code), "CL_UNKNOWN_ERROR");
}

TEST(ClErrorTest, MessageNamesCallObjectAndError) {
    Status s = clError("clEnqueueNDRangeKernel", CL_INVALID_WORK_GROUP_SIZE, "vs_brick_stats");
    EXPECT_EQ(s.code(), StatusCode::kOpenCL);
    EXPECT_EQ(s.message(), "clEnqueueNDRangeKernel(vs_brick_stats): CL_INVALID_WORK_GROUP_SIZE");
    EXPECT_EQ(clError("clFinish", CL_OUT_OF_RESOURCES).message(), "clFinish: CL_OUT_OF_RESOURCES");
    EXPECT_EQ(clError("clFinish", -4242).message(), "clFinish: CL_UNKNOWN_ERROR -4242");
    EXPECT_TRUE(clCheck(CL_SUCCESS, "clFinish").ok());
    EXPECT_FALSE(clCheck(CL_INVALID_VALUE, "clFinish").ok());
}

TEST(ClErrorTest, FailedBuildCarriesLogAndNames) {
    VS_REQUIRE_CL(ctx);
    const char* broken =
        "__kernel void vs_test_broken(__global float* out) {\n"
        "    out[get_global_id(0)] = vs_undefined_thing * 2.0f;\n"
        "}\n";
    auto before = ctx.programs().stats();
    auto r = ctx.programs().kernelFromSource("broken_test", broken, "vs_test_broken");
    ASSERT_FALSE(r.ok());
    const std::string m = r.status().message();
    EXPECT_EQ(r.status().code(), StatusCode::kOpenCL);
    EXPECT_EQ(m.rfind("clBuildProgram(broken_test): CL_BUILD_PROGRAM_FAILURE", 0), 0u) << m;
    EXPECT_NE(m.find("vs_undefined_thing"), std::string::npos) << m;  // from the build log
    EXPECT_NE(m.find("build log"), std::string::npos);
    EXPECT_NE(m.find("-cl-std=CL1.2"), std::string::npos);
    auto after = ctx.programs().stats();
    EXPECT_EQ(after.failedBuilds, before.failedBuilds + 1);
    EXPECT_EQ(after.builds, before.builds);
}

TEST(ClErrorTest, FailedIncludeNamesFileAndLine) {
    VS_REQUIRE_CL(ctx);
    auto r = ctx.programs().programFromSource(
        "include_test", "// first line\n#include \"shared/no_such_header.h\"\n");
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), StatusCode::kNotFound);
    EXPECT_NE(r.status().message().find("include_test.cl:2"), std::string::npos)
        << r.status().message();
    auto resolved = ctx.sources().resolveIncludes(
        "other.cl", "#include \"shared/brick_stats.h\"\n#include \"shared/no_such_header.h\"\n");
    ASSERT_FALSE(resolved.ok());
    EXPECT_NE(resolved.status().message().find("other.cl:2"), std::string::npos)
        << resolved.status().message();
    EXPECT_NE(resolved.status().message().find("shared/no_such_header.h"), std::string::npos);
}

TEST(ClErrorTest, UnknownKernelAndProgramAreNamed) {
    VS_REQUIRE_CL(ctx);
    auto k = ctx.programs().kernel("layout_check", "vs_no_such_kernel");
    ASSERT_FALSE(k.ok());
    EXPECT_EQ(k.status().message(),
              "clCreateKernel(vs_no_such_kernel in layout_check): CL_INVALID_KERNEL_NAME");
    auto p = ctx.programs().kernel("no_such_program", "vs_x");
    ASSERT_FALSE(p.ok());
    EXPECT_EQ(p.status().code(), StatusCode::kNotFound);
    EXPECT_NE(p.status().message().find("no_such_program.cl"), std::string::npos);
}

TEST(ClErrorTest, BadLaunchesNameTheKernel) {
    VS_REQUIRE_CL(ctx);
    auto k = ctx.programs().kernel("layout_check", "vs_layout_check");
    ASSERT_TRUE(k.ok()) << k.status().toString();
    auto out = ClBuffer::create(ctx, 256);
    ASSERT_TRUE(out.ok());
    // OpenCL 1.2: global must be a multiple of local.
    Status s = launch(ctx, **k, NDRange(100), NDRange(64), *out);
    EXPECT_EQ(s.code(), StatusCode::kOpenCL);
    EXPECT_EQ(s.message().rfind("clEnqueueNDRangeKernel(vs_layout_check): "
                                "CL_INVALID_WORK_GROUP_SIZE",
                                0),
              0u)
        << s.message();
    // Local size past the device limit: the driver's own refusal, with the ranges.
    size_t tooBig = ctx.info().maxWorkGroupSize * 2;
    s = launch(ctx, **k, NDRange(tooBig), NDRange(tooBig), *out);
    EXPECT_EQ(s.code(), StatusCode::kOpenCL);
    EXPECT_NE(s.message().find("clEnqueueNDRangeKernel(vs_layout_check): CL_INVALID_"),
              std::string::npos)
        << s.message();
    // A wrong argument: a 1-byte value where a buffer belongs.
    s = launch(ctx, **k, NDRange(1), NDRange(), uint8_t{1});
    EXPECT_NE(s.message().find("clSetKernelArg(vs_layout_check, arg 0): CL_INVALID_"),
              std::string::npos)
        << s.message();
    // Missing arguments.
    auto echo = ctx.programs().kernel("layout_check", "vs_layout_echo_brick_stats_params");
    ASSERT_TRUE(echo.ok());
    s = launch(ctx, **echo, NDRange(1), NDRange());
    EXPECT_EQ(s.message().rfind("clEnqueueNDRangeKernel(vs_layout_echo_brick_stats_params): "
                                "CL_INVALID_KERNEL_ARGS",
                                0),
              0u)
        << s.message();
    EXPECT_EQ(launch(ctx, **k, NDRange(), NDRange(), *out).code(), StatusCode::kInvalidArgument);
    EXPECT_TRUE(ctx.finish().ok());
}

TEST(ClErrorTest, BufferMisuseIsRefused) {
    VS_REQUIRE_CL(ctx);
    auto zero = ClBuffer::create(ctx, 0);
    ASSERT_FALSE(zero.ok());
    EXPECT_EQ(zero.status().code(), StatusCode::kInvalidArgument);
    auto huge = ClBuffer::create(ctx, static_cast<size_t>(ctx.info().maxAllocBytes) + 1);
    ASSERT_FALSE(huge.ok());
    EXPECT_EQ(huge.status().code(), StatusCode::kResourceExhausted);
    EXPECT_NE(huge.status().message().find("CL_DEVICE_MAX_MEM_ALLOC_SIZE"), std::string::npos);

    auto b = ClBuffer::create(ctx, 64);
    ASSERT_TRUE(b.ok());
    char host[128] = {};
    Status s = b->download(host, 65);
    EXPECT_EQ(s.code(), StatusCode::kOutOfRange);
    EXPECT_NE(s.message().find("clEnqueueReadBuffer"), std::string::npos);
    EXPECT_EQ(b->upload(host, 8, 60).code(), StatusCode::kOutOfRange);
    EXPECT_EQ(b->upload(host, 1, size_t(-1)).code(), StatusCode::kOutOfRange);
    ClBuffer empty;
    EXPECT_EQ(empty.download(host, 1).code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace vs
