// mcdem/checkpoint.hpp — the engine state a bit-identical restart needs beyond the particles
// and walls themselves: the last forces, the neighbour list with its rebuild bookkeeping, the
// per-contact history, lagged normal forces and multi-contact corrections, the Lees–Edwards
// offset and the explicit-MC kernel cache.
//
// A restart builds a new Simulation with the same box, model, dt, skin, gravity, materials,
// walls (current points and velocities) and particles (positions, velocities, spins, radii,
// exact masses via set_masses, ids), sets time and step (set_time), then calls
// restore_restart with the state captured from the original: the continued run equals the
// uninterrupted one bit for bit (python/mcdem/engine/checkpoint.py save/load; ctest checkpoint).
//
// Shapes: N particles, W walls, P pairs of the neighbour list (P = nl_j.size()); per
// (particle, wall) arrays are indexed k*W + w. Arrays are flat and row-major. Every particle
// index k here is internal (Simulation::working_particles): `order` maps it to the user's
// particle (empty: the identity, as in files written before the engine sorted).
#pragma once

#include "mcdem/types.hpp"

#include <cstdint>
#include <vector>

namespace mcdem {

class Simulation;

struct RestartState {
    std::vector<Index> order;     // (N) internal k -> user index, or empty (identity)
    std::vector<double> forces;   // (N x 3) total force of the last evaluation [N]
    std::vector<double> torques;  // (N x 3) total torque [N m]
    // neighbour list (neighbor.hpp): CSR by i; all three empty when it was never built (it is
    // then built at the next evaluation)
    std::vector<Index> nl_offsets;     // (N + 1) row offsets into nl_j
    std::vector<Index> nl_j;           // (P) partner j > i of each pair, ascending per row
    std::vector<double> nl_disp;       // (N x 3) peculiar displacement since the build [m]
    double nl_time_since_build = 0.0;  // [s]
    double nl_r_cut_max = 0.0;         // largest r_i + r_j + skin at the build [m]
    std::int64_t nl_n_builds = 0;      // builds so far
    double nl_max_disp2 = -1.0;        // largest |disp|^2 since the build [m^2] (it may exceed
                                       //   the current |disp|^2); < 0: recompute from nl_disp
                                       //   (files written before this field)
    bool nl_dirty = false;             // positions/radii/box were edited since the build: the
                                       //   list must be rebuilt at the next evaluation
    // per pair (list index) and per (particle, wall)
    std::vector<double> pair_fn;       // (P) normal force of the last evaluation [N]
    std::vector<double> pair_history;  // (P x 3) tangential spring [m]; friction only, else empty
    std::vector<double> wall_fn;       // (N*W) [N]
    std::vector<double> wall_history;  // (N*W x 3) [m]; friction only, else empty
    std::vector<double> pair_force;    // (P x 3) force on i [N]
    std::vector<double> wall_force;    // (N*W x 3) force of wall w on particle k [N]
    std::vector<double> pair_correction;  // (P x 2) MC correction, i side, j side [m]; MC only
    std::vector<double> wall_correction;  // (N*W) MC correction [m]; MC only
    double shear_offset = 0.0;            // Lees–Edwards image offset [m]
    bool forces_valid = false;            // forces/torques belong to the current positions
    std::vector<double> energy_ledger;    // (EnergyLedger::kFlat) the ledger (energy.hpp): work,
                                          //   rate, start, start_time, start_step; empty: off

    // The explicit-MC kernel cache (MCKernelCache, multicontact.hpp), flattened over particles.
    struct KernelCache {
        bool valid = false;  // false: no cache (the fields below are unused)
        // the list and sizes it was built for (a mismatch makes the MC stage rebuild it)
        std::int64_t n_builds = -1, n = -1, n_pairs = -1, n_walls = -1;
        int contact_points = -1;      // MCContactPoints it was built with
        double gamma = 0.0;           // prefactor it was built with [-]
        std::vector<std::int64_t> m;  // (n) cached contacts per particle (0: none)
        std::vector<std::int64_t> f;  // (sum m) contacts (ContactNumbering, multicontact.hpp:
                                      //   q pair, n_pairs + k*n_walls + w wall)
        std::vector<double> k;        // (sum m^2) per particle its m x m matrix K(s -> c),
                                      //   row c, zero diagonal [m/N]
    } mc_kernel_cache;
};

// Every field of RestartState once, by name, for serialisers (the bindings, and through them
// the checkpoint file): visit(name, field, columns, optional) with columns 3 for (rows x 3)
// arrays (else 1) and optional = absent in files written before the field (the default above
// then stands). R is RestartState or const RestartState. The kernel cache's fields are
// visited only by visit_kernel_cache_fields (they exist only while it is valid).
template <class R, class Visit>
void visit_restart_fields(R& r, Visit&& visit) {
    visit("order", r.order, 1, true);
    visit("forces", r.forces, 3, false);
    visit("torques", r.torques, 3, false);
    visit("nl_offsets", r.nl_offsets, 1, false);
    visit("nl_j", r.nl_j, 1, false);
    visit("nl_disp", r.nl_disp, 1, false);
    visit("nl_time_since_build", r.nl_time_since_build, 1, false);
    visit("nl_r_cut_max", r.nl_r_cut_max, 1, false);
    visit("nl_n_builds", r.nl_n_builds, 1, false);
    visit("nl_max_disp2", r.nl_max_disp2, 1, true);
    visit("nl_dirty", r.nl_dirty, 1, true);
    visit("pair_fn", r.pair_fn, 1, false);
    visit("pair_history", r.pair_history, 1, false);
    visit("wall_fn", r.wall_fn, 1, false);
    visit("wall_history", r.wall_history, 1, false);
    visit("pair_force", r.pair_force, 3, false);
    visit("wall_force", r.wall_force, 3, false);
    visit("pair_correction", r.pair_correction, 1, false);
    visit("wall_correction", r.wall_correction, 1, false);
    visit("shear_offset", r.shear_offset, 1, false);
    visit("forces_valid", r.forces_valid, 1, false);
    visit("energy_ledger", r.energy_ledger, 1, true);
}

// The kernel cache's fields (RestartState::KernelCache), all present when it is valid.
template <class K, class Visit>
void visit_kernel_cache_fields(K& k, Visit&& visit) {
    visit("mc_kcache_n_builds", k.n_builds, 1, false);
    visit("mc_kcache_n", k.n, 1, false);
    visit("mc_kcache_n_pairs", k.n_pairs, 1, false);
    visit("mc_kcache_n_walls", k.n_walls, 1, false);
    visit("mc_kcache_contact_points", k.contact_points, 1, false);
    visit("mc_kcache_gamma", k.gamma, 1, false);
    visit("mc_kcache_m", k.m, 1, false);
    visit("mc_kcache_f", k.f, 1, false);
    visit("mc_kcache_k", k.k, 1, false);
}

RestartState capture_restart(const Simulation& sim);

// Checks every field against sim (N, W, friction and multi-contact of its model), `order`
// (a permutation of 0..N-1) and the list against itself (P, offsets, 0 <= i < j < N), and the
// kernel cache for consistency; throws InputError naming the first bad field and leaves sim
// unchanged. Then installs it: the working copy becomes the user-order particles of sim
// (added as in the original) permuted by `order`.
void restore_restart(Simulation& sim, const RestartState& state);

}  // namespace mcdem
