// Checkpoint capture and restore (see mcdem/checkpoint.hpp).
#include "mcdem/checkpoint.hpp"

#include "mcdem/simulation.hpp"

#include <cmath>
#include <string>

namespace mcdem {

namespace {
[[noreturn]] void bad(const std::string& field, const std::string& what) {
    throw InputError("restart state: " + field + ": " + what);
}
void check_size(const char* field, std::size_t got, std::size_t want, const char* shape) {
    if (got != want)
        bad(field,
            std::to_string(got) + " values, expected " + std::to_string(want) + " (" + shape + ")");
}
void check_finite(const char* field, double v) {
    if (!std::isfinite(v)) bad(field, "not finite");
}
}  // namespace

RestartState capture_restart(const Simulation& s) {
    RestartState r;
    r.order = s.order_;
    r.forces = s.work().f;
    r.torques = s.work().torque;
    r.nl_offsets = s.nl_.offsets;
    r.nl_j = s.nl_.j;
    r.nl_disp = s.nl_.disp;
    r.nl_time_since_build = s.nl_.time_since_build;
    r.nl_r_cut_max = s.nl_.r_cut_max;
    r.nl_n_builds = s.nl_.n_builds;
    r.nl_max_disp2 = s.nl_.max_disp2;
    r.nl_dirty = s.nl_.dirty;
    r.pair_fn = s.pair_fn_;
    r.pair_history = s.pair_history_;
    r.wall_fn = s.wall_fn_;
    r.wall_history = s.wall_history_;
    r.pair_force = s.pair_force_;
    r.wall_force = s.wall_force_;
    r.pair_correction = s.mc_.pair_corr();
    r.wall_correction = s.mc_.wall_corr();
    r.shear_offset = s.box_.shear_offset;
    r.forces_valid = s.forces_valid_;
    if (s.ledger_.on) {
        const EnergyLedger& L = s.ledger_;
        r.energy_ledger.assign(L.work.begin(), L.work.end());
        r.energy_ledger.insert(r.energy_ledger.end(), L.rate.begin(), L.rate.end());
        r.energy_ledger.insert(r.energy_ledger.end(), L.start.begin(), L.start.end());
        r.energy_ledger.push_back(L.start_time);
        r.energy_ledger.push_back(static_cast<double>(L.start_step));
    }
    const MCKernelCache& C = s.mc_.kernel_cache();
    if (C.valid) {
        RestartState::KernelCache& K = r.mc_kernel_cache;
        K.valid = true;
        K.n_builds = C.n_builds;
        K.n = C.n;
        K.n_pairs = C.n_pairs;
        K.n_walls = C.n_walls;
        K.contact_points = C.contact_points;
        K.gamma = C.gamma;
        for (std::size_t k = 0; k < C.f.size(); ++k) {
            K.m.push_back(static_cast<std::int64_t>(C.f[k].size()));
            K.f.insert(K.f.end(), C.f[k].begin(), C.f[k].end());
            K.k.insert(K.k.end(), C.k[k].begin(), C.k[k].end());
        }
    }
    return r;
}

namespace {
// internal k -> user index: empty (identity) or a permutation of 0..N-1
void validate_order(const RestartState& r, std::size_t n) {
    if (!r.order.empty()) {
        check_size("order", r.order.size(), n, "N, or empty");
        std::vector<char> seen(n, 0);
        for (std::size_t k = 0; k < n; ++k) {
            const Index u = r.order[k];
            if (u < 0 || static_cast<std::size_t>(u) >= n || seen[u])
                bad("order", "not a permutation of 0..N-1 (entry " + std::to_string(k) + ")");
            seen[u] = 1;
        }
    }
}

// the CSR half list: N + 1 ascending offsets from 0, rows ascending with i < j < N
void validate_neighbor_list(const RestartState& r, std::size_t n) {
    if (!r.nl_offsets.empty()) {
        check_size("nl_offsets", r.nl_offsets.size(), n + 1, "N + 1");
        if (r.nl_offsets[0] != 0) bad("nl_offsets", "must start at 0");
        for (std::size_t k = 0; k < n; ++k)
            if (r.nl_offsets[k + 1] < r.nl_offsets[k])
                bad("nl_offsets", "decreases at row " + std::to_string(k));
        check_size("nl_j", r.nl_j.size(), static_cast<std::size_t>(r.nl_offsets[n]),
                   "nl_offsets[N] pairs");
        for (std::size_t k = 0; k < n; ++k)
            for (Index q = r.nl_offsets[k]; q < r.nl_offsets[k + 1]; ++q) {
                const Index j = r.nl_j[q];
                if (!(j > static_cast<Index>(k) && static_cast<std::size_t>(j) < n &&
                      (q == r.nl_offsets[k] || j > r.nl_j[q - 1])))
                    bad("nl_j", "pair " + std::to_string(q) + " of row " + std::to_string(k) +
                                    " has j = " + std::to_string(j) +
                                    " (rows: ascending, i < j < N)");
            }
        check_size("nl_disp", r.nl_disp.size(), 3 * n, "N x 3");
    } else {
        check_size("nl_j", r.nl_j.size(), 0, "empty without nl_offsets");
        check_size("nl_disp", r.nl_disp.size(), 0, "empty without nl_offsets");
        if (r.forces_valid && n > 0) bad("forces_valid", "true without a neighbour list");
    }
    check_finite("nl_time_since_build", r.nl_time_since_build);
    check_finite("nl_r_cut_max", r.nl_r_cut_max);
    check_finite("nl_max_disp2", r.nl_max_disp2);
    if (r.nl_n_builds < 0) bad("nl_n_builds", "negative");
    check_finite("shear_offset", r.shear_offset);
}

// per pair and per (particle, wall) arrays: sized for the list, the walls and the physics on
void validate_contact_arrays(const RestartState& r, std::size_t nwc, bool fr, bool mc) {
    const std::size_t np = r.nl_j.size();
    check_size("pair_fn", r.pair_fn.size(), np, "P");
    check_size("pair_history", r.pair_history.size(), fr ? 3 * np : 0,
               fr ? "P x 3" : "empty: no friction");
    check_size("wall_fn", r.wall_fn.size(), nwc, "N*W");
    check_size("wall_history", r.wall_history.size(), fr ? 3 * nwc : 0,
               fr ? "N*W x 3" : "empty: no friction");
    check_size("pair_force", r.pair_force.size(), 3 * np, "P x 3");
    check_size("wall_force", r.wall_force.size(), 3 * nwc, "N*W x 3");
    check_size("pair_correction", r.pair_correction.size(), mc ? 2 * np : 0,
               mc ? "P x 2" : "empty: no multi-contact");
    check_size("wall_correction", r.wall_correction.size(), mc ? nwc : 0,
               mc ? "N*W" : "empty: no multi-contact");
}

// the explicit kernel cache: per-particle sizes m that add up to the lengths of f and k
void validate_kernel_cache(const RestartState::KernelCache& K) {
    if (!K.valid) return;
    if (K.n < 0 || K.n_pairs < 0 || K.n_walls < 0 || K.n_builds < 0)
        bad("mc_kernel_cache", "negative size or build count");
    check_size("mc_kernel_cache.m", K.m.size(), static_cast<std::size_t>(K.n), "n of the cache");
    std::size_t sf = 0, sk = 0;  // sums of m and m^2, bounded by the sizes of f and k
    for (std::size_t c = 0; c < K.m.size(); ++c) {
        if (K.m[c] < 0) bad("mc_kernel_cache.m", "particle " + std::to_string(c) + ": negative");
        const std::size_t m = static_cast<std::size_t>(K.m[c]);
        if (m > K.f.size() - sf) bad("mc_kernel_cache.f", "shorter than the sum of m");
        if (m > 0 && m > (K.k.size() - sk) / m)
            bad("mc_kernel_cache.k", "shorter than the sum of m^2");
        sf += m;
        sk += m * m;
    }
    check_size("mc_kernel_cache.f", K.f.size(), sf, "sum of m");
    check_size("mc_kernel_cache.k", K.k.size(), sk, "sum of m^2");
}

// the ledger: empty (off) or every accumulator, finite
void validate_energy_ledger(const std::vector<double>& e) {
    if (e.empty()) return;
    check_size("energy_ledger", e.size(), EnergyLedger::kFlat, "work, rate, start, t0, step0");
    for (double v : e) check_finite("energy_ledger", v);
}

EnergyLedger ledger_of(const std::vector<double>& e) {
    EnergyLedger L;
    if (e.empty()) return L;
    L.on = true;
    std::size_t o = 0;
    for (double& v : L.work) v = e[o++];
    for (double& v : L.rate) v = e[o++];
    for (double& v : L.start) v = e[o++];
    L.start_time = e[o++];
    L.start_step = static_cast<std::int64_t>(e[o]);
    return L;
}

void install_kernel_cache(MCKernelCache& C, const RestartState::KernelCache& K) {
    C = MCKernelCache{};
    if (!K.valid) return;
    C.n_builds = K.n_builds;
    C.n = K.n;
    C.n_pairs = K.n_pairs;
    C.n_walls = K.n_walls;
    C.contact_points = K.contact_points;
    C.gamma = K.gamma;
    C.f.resize(K.m.size());
    C.k.resize(K.m.size());
    std::size_t of = 0, ok = 0;
    for (std::size_t c = 0; c < K.m.size(); ++c) {
        const std::size_t m = static_cast<std::size_t>(K.m[c]);
        C.f[c].assign(K.f.begin() + of, K.f.begin() + of + m);
        C.k[c].assign(K.k.begin() + ok, K.k.begin() + ok + m * m);
        of += m;
        ok += m * m;
    }
    C.valid = true;
}
}  // namespace

void restore_restart(Simulation& s, const RestartState& r) {
    // ---- validate everything before touching the simulation
    const std::size_t n = static_cast<std::size_t>(s.p_.size()), nwc = n * s.walls_.size();
    validate_order(r, n);
    check_size("forces", r.forces.size(), 3 * n, "N x 3");
    check_size("torques", r.torques.size(), 3 * n, "N x 3");
    validate_neighbor_list(r, n);
    validate_contact_arrays(r, nwc, s.model_.has_friction(), s.mc_.enabled());
    validate_kernel_cache(r.mc_kernel_cache);
    validate_energy_ledger(r.energy_ledger);

    // ---- install
    s.adopt_order(r.order);
    s.work().f = r.forces;
    s.work().torque = r.torques;
    s.push();
    NeighborList& nl = s.nl_;
    nl.offsets = r.nl_offsets;
    nl.j = r.nl_j;
    nl.i.resize(nl.j.size());
    for (Index k = 0; k + 1 < static_cast<Index>(nl.offsets.size()); ++k)
        for (Index q = nl.offsets[k]; q < nl.offsets[k + 1]; ++q) nl.i[q] = k;
    nl.build_transpose(s.p_.size());
    nl.disp = r.nl_disp;
    if (r.nl_max_disp2 >= 0.0) nl.max_disp2 = r.nl_max_disp2;
    else nl.recompute_max_disp();
    nl.time_since_build = r.nl_time_since_build;
    nl.r_cut_max = r.nl_r_cut_max;
    nl.n_builds = r.nl_n_builds;
    nl.dirty = r.nl_offsets.empty() || r.nl_dirty;
    s.box_.shear_offset = r.shear_offset;
    s.resize_pair_arrays();
    s.pair_fn_ = r.pair_fn;
    s.pair_history_ = r.pair_history;
    s.wall_fn_ = r.wall_fn;
    s.wall_history_ = r.wall_history;
    s.pair_force_ = r.pair_force;
    s.wall_force_ = r.wall_force;
    s.mc_.pair_corr() = r.pair_correction;
    s.mc_.wall_corr() = r.wall_correction;
    s.forces_valid_ = r.forces_valid;
    install_kernel_cache(s.mc_.kernel_cache(), r.mc_kernel_cache);
    s.ledger_ = ledger_of(r.energy_ledger);
}

}  // namespace mcdem
