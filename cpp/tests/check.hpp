// cpp/tests/check.hpp — a minimal self-contained test harness (no external framework).
//
//   CHECK(cond)                 records a failure (file:line, expression) and continues
//   CHECK_CLOSE(a, b, rel)      |a - b| <= rel * max(|a|, |b|, tiny)
//   CHECK_NEAR(a, b, abs)       |a - b| <= abs
//   TEST(name) { ... }          registers a test; RUN_ALL() runs them and returns the exit code
#pragma once

#include <cmath>
#include <cstdio>
#include <functional>
#include <string>
#include <vector>

namespace mcdem_test {

inline int& failures() {
    static int n = 0;
    return n;
}
inline std::vector<std::pair<std::string, std::function<void()>>>& registry() {
    static std::vector<std::pair<std::string, std::function<void()>>> r;
    return r;
}
struct Register {
    Register(const char* name, std::function<void()> f) {
        registry().emplace_back(name, std::move(f));
    }
};
inline void fail(const char* file, int line, const std::string& what) {
    ++failures();
    std::fprintf(stderr, "  FAIL %s:%d: %s\n", file, line, what.c_str());
}
inline bool close_rel(double a, double b, double rel) {
    if (!std::isfinite(a) || !std::isfinite(b)) return false;
    const double s = std::max({std::abs(a), std::abs(b), 1e-300});
    return std::abs(a - b) <= rel * s;
}
inline int run_all() {
    for (auto& [name, f] : registry()) {
        const int before = failures();
        try {
            f();
        } catch (const std::exception& e) {
            fail(__FILE__, __LINE__, std::string("uncaught exception: ") + e.what());
        }
        std::fprintf(stderr, "%s %s\n", failures() == before ? "[ ok ]" : "[FAIL]", name.c_str());
    }
    std::fprintf(stderr, "%d failure(s) in %zu test(s)\n", failures(), registry().size());
    return failures() == 0 ? 0 : 1;
}

}  // namespace mcdem_test

#define CHECK(cond)                                               \
    do {                                                          \
        if (!(cond)) mcdem_test::fail(__FILE__, __LINE__, #cond); \
    } while (0)
#define CHECK_CLOSE(a, b, rel)                                                                     \
    do {                                                                                           \
        const double _a = (a), _b = (b);                                                           \
        if (!mcdem_test::close_rel(_a, _b, (rel)))                                                 \
            mcdem_test::fail(                                                                      \
                __FILE__, __LINE__,                                                                \
                std::string(#a " ~ " #b ": ") + std::to_string(_a) + " vs " + std::to_string(_b) + \
                    " (rel " +                                                                     \
                    std::to_string(std::abs(_a - _b) / std::max(std::abs(_b), 1e-300)) + ")");     \
    } while (0)
#define CHECK_NEAR(a, b, tol)                                                                      \
    do {                                                                                           \
        const double _a = (a), _b = (b);                                                           \
        if (!(std::abs(_a - _b) <= (tol)))                                                         \
            mcdem_test::fail(                                                                      \
                __FILE__, __LINE__,                                                                \
                std::string(#a " ~ " #b ": ") + std::to_string(_a) + " vs " + std::to_string(_b)); \
    } while (0)
#define TEST_CAT2(a, b) a##b
#define TEST_CAT(a, b) TEST_CAT2(a, b)
#define TEST(name)                                                 \
    static void name();                                            \
    static mcdem_test::Register TEST_CAT(reg_, name)(#name, name); \
    static void name()
