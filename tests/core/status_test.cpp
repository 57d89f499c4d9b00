// Status, Result and the error macros.
#include "volstream/core/status.h"

#include <gtest/gtest.h>

#include "volstream/core/types.h"

namespace vs {
namespace {

Result<int> parsePositive(int v) {
    if (v <= 0) return invalidArgument("not positive: " + std::to_string(v));
    return v;
}

Result<int> doubled(int v) {
    VS_ASSIGN_OR_RETURN(int x, parsePositive(v));
    return 2 * x;
}

Status checkBoth(int a, int b) {
    VS_RETURN_IF_ERROR(parsePositive(a));
    VS_RETURN_IF_ERROR(parsePositive(b));
    return Status::Ok();
}

TEST(Status, OkAndErrorsCarryCodeAndMessage) {
    EXPECT_TRUE(Status::Ok().ok());
    Status s = notFound("foo.nrrd");
    EXPECT_FALSE(s.ok());
    EXPECT_EQ(s.code(), StatusCode::kNotFound);
    EXPECT_EQ(s.toString(), "NotFound: foo.nrrd");
    EXPECT_EQ(s.withContext("step 3").message(), "step 3: foo.nrrd");
}

TEST(Status, MacrosPropagateTheFirstError) {
    EXPECT_EQ(*doubled(4), 8);
    Result<int> r = doubled(-1);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().message(), "not positive: -1");
    EXPECT_TRUE(checkBoth(1, 2).ok());
    EXPECT_EQ(checkBoth(1, -5).message(), "not positive: -5");
}

TEST(CheckDeathTest, CheckPrintsBothOperands) {
    int a = 3, b = 4;
    EXPECT_DEATH(VS_CHECK_EQ(a, b), "a == b with 3 vs 4");
}

TEST(Types, ScalarTypeNamesAndAliases) {
    EXPECT_EQ(parseScalarType("unsigned char"), ScalarType::kUInt8);
    EXPECT_EQ(parseScalarType("short"), ScalarType::kInt16);
    EXPECT_EQ(parseScalarType("Float32"), ScalarType::kFloat32);
    EXPECT_EQ(parseScalarType("double"), ScalarType::kFloat64);
    EXPECT_EQ(parseScalarType("uint64_t"), ScalarType::kUInt64);
    EXPECT_FALSE(parseScalarType("complex64").has_value());
    EXPECT_EQ(scalarSize(ScalarType::kInt16), 2u);
    EXPECT_STREQ(scalarTypeName(ScalarType::kFloat64), "float64");
}

TEST(Types, DimsCountIs64Bit) {
    Dims3 d{4096, 4096, 4096};
    EXPECT_EQ(d.count(), int64_t(1) << 36);
    EXPECT_EQ(toString(Dims3{64, 64, 93}), "64x64x93");
}

}  // namespace
}  // namespace vs
