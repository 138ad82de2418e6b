// Particle order: the working copy in internal (spatially sorted) order and the user's
// order at the API (Simulation::pull / push), the permutations that move between them with
// every per-particle, per-pair and per-(particle, wall) field, and particle removal.
#include "mcdem/parallel.hpp"
#include "mcdem/simulation.hpp"

#include <algorithm>
#include <numeric>

namespace mcdem {

void Simulation::set_spatial_sort(bool on) {
    spatial_sort_ = on;
    nl_.dirty = true;  // the next rebuild sorts (or restores the user order)
}

void Simulation::pull() {
    if (!sorted_) return;
    StageClock clock(timers_, Stage::sync);
    const Index n = p_.size();
#pragma omp parallel for schedule(static) if (n >= parallel::kParallelMin)
    for (Index k = 0; k < n; ++k) {
        const Index u = order_[k];
        for (int c = 0; c < 3; ++c) {
            w_.x[3 * k + c] = p_.x[3 * u + c];
            w_.v[3 * k + c] = p_.v[3 * u + c];
            w_.omega[3 * k + c] = p_.omega[3 * u + c];
        }
    }
}

void Simulation::push() {
    if (!sorted_) return;
    StageClock clock(timers_, Stage::sync);
    const Index n = p_.size();
#pragma omp parallel for schedule(static) if (n >= parallel::kParallelMin)
    for (Index u = 0; u < n; ++u) {
        const Index k = rank_[u];
        for (int c = 0; c < 3; ++c) {
            p_.x[3 * u + c] = w_.x[3 * k + c];
            p_.v[3 * u + c] = w_.v[3 * k + c];
            p_.omega[3 * u + c] = w_.omega[3 * k + c];
            p_.f[3 * u + c] = w_.f[3 * k + c];
            p_.torque[3 * u + c] = w_.torque[3 * k + c];
        }
    }
}

namespace {
// to[m] = from[src[m]] for every field of the particles
void gather_particles(const Particles& from, const std::vector<Index>& src, Particles& to) {
    const Index n = static_cast<Index>(src.size());
    to.resize(n);
    Particles::visit_fields(from, to, [&](const auto& in, auto& out, int width) {
#pragma omp parallel for schedule(static) if (n >= parallel::kParallelMin)
        for (Index m = 0; m < n; ++m)
            for (int c = 0; c < width; ++c) out[width * m + c] = in[width * src[m] + c];
    });
}

// rows of a (N x width) array: b[m] = a[src[m]]
void gather_rows(std::vector<double>& a, const std::vector<Index>& src, std::size_t width) {
    if (a.empty()) return;
    std::vector<double> b(a.size());
    for (std::size_t m = 0; m < src.size(); ++m)
        for (std::size_t c = 0; c < width; ++c) b[m * width + c] = a[src[m] * width + c];
    a.swap(b);
}
}  // namespace

void Simulation::adopt_order(const std::vector<Index>& order) {
    const Index n = p_.size();
    bool identity = true;
    for (Index k = 0; k < static_cast<Index>(order.size()) && identity; ++k)
        identity = order[k] == k;
    sorted_ = false;
    if (identity) {
        w_ = Particles{};
        std::vector<Index>().swap(order_);
        std::vector<Index>().swap(rank_);
        return;
    }
    gather_particles(p_, order, w_);
    order_ = order;
    rank_.resize(n);
    for (Index k = 0; k < n; ++k) rank_[order_[k]] = k;
    sorted_ = true;
}

void Simulation::reorder(const std::vector<Index>& src) {
    const Index n = p_.size();
    std::vector<Index> new_index(n), new_order(n);
    bool identity = true;
    for (Index m = 0; m < n; ++m) {
        new_index[src[m]] = m;
        new_order[m] = to_user(src[m]);
        identity = identity && new_order[m] == m;
    }
    if (identity) {
        if (sorted_) gather_particles(w_, src, p_);  // back to the user's order: p_ is the state
        w_ = Particles{};
        std::vector<Index>().swap(order_);
        std::vector<Index>().swap(rank_);
        sorted_ = false;
    } else {
        Particles next;
        gather_particles(work(), src, next);
        w_ = std::move(next);
        order_ = std::move(new_order);
        rank_.resize(n);
        for (Index m = 0; m < n; ++m) rank_[order_[m]] = m;
        sorted_ = true;
    }
    permute_wall_rows(src);  // per (particle, wall) rows follow their particle
    // pairs: persistent fields carried to the new numbering; the per-evaluation results
    // are recomputed by the next evaluation (forces_valid_ is false after a reorder outside
    // a step, and a reorder inside a step precedes the force stages)
    nl_.renumber(new_index, pair_fields());
    resize_pair_arrays();
    ++n_reorders_;
}

void Simulation::permute_wall_rows(const std::vector<Index>& src) {
    const std::size_t nw = walls_.size(), n = src.size();
    if (nw == 0) return;
    std::vector<Index> slot_src(n * nw);
    for (std::size_t m = 0; m < n; ++m)
        for (std::size_t w = 0; w < nw; ++w)
            slot_src[m * nw + w] = static_cast<Index>(src[m] * nw + w);
    gather_rows(wall_force_, slot_src, 3);
    gather_rows(wall_fn_, slot_src, 1);
    gather_rows(wall_history_, slot_src, 3);
    gather_rows(mc_.wall_corr(), slot_src, 1);
}

void Simulation::remove_particles(const std::vector<Index>& user_indices) {
    const Index n = p_.size();
    std::vector<char> gone(n, 0);
    for (const Index u : user_indices) {
        if (u < 0 || u >= n)
            throw InputError("remove_particles: particle index " + std::to_string(u) +
                             " out of range [0, " + std::to_string(n) + ")");
        gone[u] = 1;
    }
    // back to the user's order: p_ then holds every field, and the neighbour list, the pair
    // fields and the per-(particle, wall) rows are numbered by user index
    if (sorted_) reorder(rank_);
    // survivors first (in their order), the removed after them: one permutation, carried by
    // the list renumbering like a spatial re-sort, then the removed tail is dropped
    std::vector<Index> src, new_index(n);
    src.reserve(n);
    for (Index u = 0; u < n; ++u)
        if (!gone[u]) {
            new_index[u] = static_cast<Index>(src.size());
            src.push_back(u);
        }
    const Index n_keep = static_cast<Index>(src.size());
    if (n_keep == n) return;
    for (Index u = 0; u < n; ++u)
        if (gone[u]) {
            new_index[u] = static_cast<Index>(src.size());
            src.push_back(u);
            lost_ids_.push_back(p_.id[u]);
            lost_steps_.push_back(step_);
        }
    permute_wall_rows(src);
    nl_.renumber(new_index, pair_fields());
    src.resize(n_keep);
    Particles next;
    gather_particles(p_, src, next);
    p_ = std::move(next);
    // a list over the survivors only (history carried by key: pairs with a removed particle
    // now have an index >= n_keep and find no partner); the next evaluation re-sorts
    nl_.build(p_, box_, pair_fields());
    nl_.dirty = true;
    resize_pair_arrays();
    forces_valid_ = false;
}

}  // namespace mcdem
