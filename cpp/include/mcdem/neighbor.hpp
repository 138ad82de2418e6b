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

#include <algorithm>
#include <vector>

namespace mcdem {

// A per-pair array that survives rebuilds (tangential history, lagged MC forces, ...).
struct PairField {
    std::vector<double>* data;  // (P x width), zero for new pairs
    int width;
    bool odd;  // a quantity of i relative to j (the tangential spring): it
               //   changes sign when a renumbering reverses the pair to (j, i)
};

struct NeighborList {
    double skin = 0.0;  // [m]
    // CSR by i (half list)
    std::vector<Index> offsets;  // (N + 1)
    std::vector<Index> j;        // (P)
    std::vector<Index> i;        // (P) owner row of each pair
    // transpose: pairs where the particle is the j side, ascending pair index
    std::vector<Index> t_offsets;  // (N + 1)
    std::vector<Index> t_pairs;    // (P)
    // rebuild bookkeeping
    std::vector<double> disp;       // (N x 3) peculiar displacement since build [m]
    double time_since_build = 0.0;  // [s]
    double r_cut_max = 0.0;         // largest r_i + r_j + skin at the last build [m]
    std::int64_t n_builds = 0;
    bool dirty = true;  // force a rebuild at the next check

    Index n_pairs() const { return static_cast<Index>(j.size()); }

    // Rebuild from scratch, carrying `fields` over by (i, j) key.
    void build(const Particles& p, const Box& box, const std::vector<PairField>& fields);

    // The particles were renumbered, particle k is now new_index[k] (a permutation of the
    // N particles; a list built before particles were added covers only the first ones): re-key
    // every pair to (min, max) of its new ends, sort the rows, carry `fields` along (negating
    // the odd ones of a reversed pair), rebuild the transpose and permute disp. O(P) plus the
    // row sorts. A following build() then carries the fields by key as usual.
    void renumber(const std::vector<Index>& new_index, const std::vector<PairField>& fields);

    double max_disp2 = 0.0;  // largest |disp|^2, kept current by accumulate [m^2]

    // True when the list may have missed a pair (see the rebuild rule above).
    bool needs_rebuild(const Box& box) const;

    // Recompute max_disp2 from disp (after restoring a checkpoint).
    void recompute_max_disp() {
        max_disp2 = 0.0;
        for (std::size_t k = 0; k + 2 < disp.size(); k += 3)
            max_disp2 = std::max(max_disp2, disp[k] * disp[k] + disp[k + 1] * disp[k + 1] +
                                                disp[k + 2] * disp[k + 2]);
    }

    // Add particle k's peculiar displacement (v - stream) dt of this step; returns the new
    // |disp_k|^2 (the step loop fuses this into its drift pass and reduces the maximum).
    double accumulate_one(const Particles& p, const Box& box, double dt, Index k) {
        double vx = p.v[3 * k];
        if (box.sheared()) vx -= box.stream_velocity(p.x[3 * k + 1]);
        double* d = &disp[3 * k];
        d[0] += vx * dt;
        d[1] += p.v[3 * k + 1] * dt;
        d[2] += p.v[3 * k + 2] * dt;
        return d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    }

    // Rebuild the transpose from (offsets, j).
    void build_transpose(Index n);
};

// Spatial order for cache locality: the particles sorted by the cell of the neighbour grid
// (NeighborList::build's cells, edge >= 2 r_max + skin) they lie in, cells along a Morton
// (Z-order) curve, the particles of one cell in the order of `visit` (a permutation of the
// particle indices; the caller passes them by ascending user index, so the result is a pure
// function of the positions — not of the current order, the thread count or the history).
// Returns the particle indices in their new order (out[m] = the particle placed at m).
// O(N) plus a sort of the occupied cells' keys.
std::vector<Index> spatial_order(const Particles& p, const Box& box, double skin,
                                 const std::vector<Index>& visit);

}  // namespace mcdem
