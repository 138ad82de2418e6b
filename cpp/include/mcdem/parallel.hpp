// mcdem/parallel.hpp — thin OpenMP wrappers (the engine also builds without OpenMP) and
// thread-count-independent reductions.
//
// Determinism rule of the engine: every parallel loop writes only to its own index, and
// every floating-point sum over particles or contacts is taken in fixed blocks of
// kBlock items whose partial sums are added in block order — so the result is bit-identical
// for any number of threads.
#pragma once

#include "mcdem/types.hpp"

#include <algorithm>
#include <cstdint>
#include <vector>
#ifdef _OPENMP
#include <omp.h>
#endif

namespace mcdem::parallel {

inline int max_threads() {
#ifdef _OPENMP
    return omp_get_max_threads();
#else
    return 1;
#endif
}
inline int thread_id() {
#ifdef _OPENMP
    return omp_get_thread_num();
#else
    return 0;
#endif
}
inline int team_size() {
#ifdef _OPENMP
    return omp_get_num_threads();
#else
    return 1;
#endif
}
inline void set_num_threads(int n) {
#ifdef _OPENMP
    omp_set_num_threads(n);
#else
    (void)n;
#endif
}

constexpr std::int64_t kBlock = 1024;

// Loops over fewer items than this run on one thread: below it the fork/join cost of an
// OpenMP region exceeds the work (a 32-particle implicit multi-contact step ran 10x slower
// on 2 busy cores). Results do not depend on it (determinism rule above).
constexpr std::int64_t kParallelMin = 2048;

// Deterministic sum of W-component values value(k, out[W]) over k in [0, n).
template <int W, class F>
void block_sum(std::int64_t n, F&& value, double* result) {
    const std::int64_t n_blocks = (n + kBlock - 1) / kBlock;
    std::vector<double> partial(static_cast<std::size_t>(n_blocks) * W, 0.0);
#pragma omp parallel for schedule(static) if (n >= kParallelMin)
    for (std::int64_t b = 0; b < n_blocks; ++b) {
        double acc[W] = {};
        const std::int64_t end = std::min<std::int64_t>(n, (b + 1) * kBlock);
        for (std::int64_t k = b * kBlock; k < end; ++k) value(k, acc);
        for (int c = 0; c < W; ++c) partial[b * W + c] = acc[c];
    }
    for (int c = 0; c < W; ++c) result[c] = 0.0;
    for (std::int64_t b = 0; b < n_blocks; ++b)
        for (int c = 0; c < W; ++c) result[c] += partial[b * W + c];
}

// Deterministic argmax candidate (value and the pair of indices it belongs to): the larger
// value wins, ties go to the smaller first index, so merging per-thread candidates in any
// order gives the same winner.
struct ArgMax {
    double value = 0.0;
    Index a = -1, b = -1;
    void offer(double v, Index aa, Index bb) {
        if (v > value || (v == value && aa >= 0 && (a < 0 || aa < a))) {
            value = v;
            a = aa;
            b = bb;
        }
    }
    void merge(const ArgMax& o) { offer(o.value, o.a, o.b); }
};

}  // namespace mcdem::parallel
