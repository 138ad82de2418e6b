// mcdem/neighbor.hpp — cell list + Verlet (half) pair list with skin, CSR by particle i,
// its transpose (CSR by j), and the transfer of per-pair history across rebuilds.
//
// Pair p = (i, j) with i < j and |x_i - x_j| (minimum image) < r_i + r_j + skin. Row i holds
// its j's sorted ascending, so the list order is a pure function of the geometry — never of
// the thread count — and per-pair history is carried to a new list by merging sorted rows.
//
// Rebuild rule: with d_max the largest peculiar displacement since the last build (the
// displacement minus the imposed Lees–Edwards stream, integrated each step), a pair can only
// close its gap if  2 d_max + shear_rate * r_cut * t_since_build >= skin.
#pragma once

#include "mcdem/box.hpp"
#include "mcdem/particles.hpp"

#include <vector>

namespace mcdem {

// A per-pair array that survives rebuilds (tangential history, lagged MC forces, ...).
struct PairField {
    std::vector<double>* data;  // (P x width), zero for new pairs
    int width;
};

struct NeighborList {
    double skin = 0.0;                 // [m]
    // CSR by i (half list)
    std::vector<Index> offsets;        // (N + 1)
    std::vector<Index> j;              // (P)
    std::vector<Index> i;              // (P) owner row of each pair
    // transpose: pairs where the particle is the j side, ascending pair index
    std::vector<Index> t_offsets;      // (N + 1)
    std::vector<Index> t_pairs;        // (P)
    // rebuild bookkeeping
    std::vector<double> disp;          // (N x 3) peculiar displacement since build [m]
    double time_since_build = 0.0;     // [s]
    double r_cut_max = 0.0;            // largest r_i + r_j + skin at the last build [m]
    std::int64_t n_builds = 0;
    bool dirty = true;                 // force a rebuild at the next check

    Index n_pairs() const { return static_cast<Index>(j.size()); }

    // Rebuild from scratch, carrying `fields` over by (i, j) key.
    void build(const Particles& p, const Box& box, const std::vector<PairField>& fields);

    // True when the list may have missed a pair (see the rebuild rule above).
    bool needs_rebuild(const Box& box) const;

    // Accumulate this step's peculiar displacement (v - stream) dt of every particle.
    void accumulate(const Particles& p, const Box& box, double dt);

    // Rebuild the transpose from (offsets, j).
    void build_transpose(Index n);
};

}  // namespace mcdem
