// VS_CHECK / VS_DCHECK: programmer errors abort and print both operands (pbrt's check.h).
#pragma once

#include <sstream>
#include <string>

namespace vs::detail {
[[noreturn]] void checkFailed(const char* file, int line, const std::string& what);

template <typename A, typename B>
[[noreturn]] void checkOpFailed(const char* file, int line, const char* expr, const A& a,
                                const B& b) {
    std::ostringstream os;
    os << expr << " with " << a << " vs " << b;
    checkFailed(file, line, os.str());
}
}  // namespace vs::detail

#define VS_CHECK(cond)                                                     \
    do {                                                                   \
        if (!(cond)) ::vs::detail::checkFailed(__FILE__, __LINE__, #cond); \
    } while (0)

#define VS_CHECK_OP(a, op, b)                                                                 \
    do {                                                                                      \
        auto&& vs_a_ = (a);                                                                   \
        auto&& vs_b_ = (b);                                                                   \
        if (!(vs_a_ op vs_b_))                                                                \
            ::vs::detail::checkOpFailed(__FILE__, __LINE__, #a " " #op " " #b, vs_a_, vs_b_); \
    } while (0)

#define VS_CHECK_EQ(a, b) VS_CHECK_OP(a, ==, b)
#define VS_CHECK_NE(a, b) VS_CHECK_OP(a, !=, b)
#define VS_CHECK_LT(a, b) VS_CHECK_OP(a, <, b)
#define VS_CHECK_LE(a, b) VS_CHECK_OP(a, <=, b)
#define VS_CHECK_GT(a, b) VS_CHECK_OP(a, >, b)
#define VS_CHECK_GE(a, b) VS_CHECK_OP(a, >=, b)

#ifdef NDEBUG
#define VS_DCHECK(cond) \
    do {                \
    } while (0)
#else
#define VS_DCHECK(cond) VS_CHECK(cond)
#endif
