// mcdem/types.hpp — scalar, vector and index types, error types and unit conventions.
//
// Conventions used throughout the engine:
//   * SI units everywhere: lengths [m], masses [kg], times [s], forces [N], stresses [Pa].
//   * Per-particle vector fields are stored row-major as flat `std::vector<double>` of length
//     3*N ("(N x 3)"), so that Python receives zero-copy (N, 3) float64 views.
//   * Contact normal n of pair (i, j) points from j to i; the force stored for a pair is the
//     force exerted ON i BY j (j receives the opposite). Overlap delta > 0 means contact.
//   * Stress is reported compression-positive.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cstdint>
#include <stdexcept>
#include <string>

// Forces inlining of a small function that a hot loop calls (the compiler otherwise keeps some
// out of line, passing their results through memory).
#if defined(__GNUC__) || defined(__clang__)
#define MCDEM_ALWAYS_INLINE inline __attribute__((always_inline))
#else
#define MCDEM_ALWAYS_INLINE inline
#endif

namespace mcdem {

using Real = double;
using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Index = std::int32_t;  // particle and pair indices (N, P < 2^31)

// Map a row of a flat (N x 3) array as an Eigen vector (no copy).
inline Eigen::Map<Vec3> row3(double* base, Index k) { return Eigen::Map<Vec3>(base + 3 * k); }
inline Eigen::Map<const Vec3> row3(const double* base, Index k) {
    return Eigen::Map<const Vec3>(base + 3 * k);
}

// Bad user input: offending particle / wall / parameter is named in the message.
// Bound to Python as mcdem.InputError (a ValueError).
struct InputError : std::invalid_argument {
    using std::invalid_argument::invalid_argument;
};

// A numerical failure during a run (NaN, overlap past the guard threshold, runaway
// multi-contact correction). Bound to Python as mcdem.SimulationError (a RuntimeError).
struct SimulationError : std::runtime_error {
    SimulationError(const std::string& what, std::int64_t step_, Index particle_a_,
                    Index particle_b_, std::string kind_, int wall_ = -1)
        : std::runtime_error(what),
          step(step_),
          particle_a(particle_a_),
          particle_b(particle_b_),
          wall(wall_),
          kind(std::move(kind_)) {}
    std::int64_t step;  // step at which the failure was detected
    Index particle_a;   // first offending particle (user index), -1 if none
    Index particle_b;   // second offending particle (user index), -1 if none
    int wall;           // offending wall (a particle–wall contact), -1 if none
    std::string kind;   // "nan", "overlap", "multicontact", "lost"
};

}  // namespace mcdem
