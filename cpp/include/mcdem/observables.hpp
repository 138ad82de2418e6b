// mcdem/observables.hpp — observables computed from the state and the per-contact forces of
// the last force evaluation.
//
// Stress (compression positive), e.g. Christoffersen, Mehrabadi & Nemat-Nasser, J. Appl.
// Mech. 48 (1981) 339; with peculiar velocities v' = v - shear_rate (y - y_lo) e_x:
//   sigma = (1/V) [ sum_i m_i v'_i (x) v'_i  +  sum_c l_c (x) f_c ]
// where for a pair c = (i, j): l_c = x_i - x_j (minimum image), f_c the force on i;
// for a wall contact: l_c = x_i - x_contact (centre minus contact point), f_c the wall's force.
// The sums here are NOT divided by a volume: the caller chooses V (box, or platen height).
#pragma once

#include "mcdem/simulation.hpp"

#include <cstdint>
#include <vector>

namespace mcdem {

struct Observables {
    Mat3 virial_contact = Mat3::Zero();  // sum_c l_c (x) f_c          [N m]
    Mat3 virial_kinetic = Mat3::Zero();  // sum_i m_i v'_i (x) v'_i     [N m]
    double kinetic_energy = 0.0;         // sum (1/2) m |v'|^2 (peculiar) [J]
    double rotational_energy = 0.0;      // sum (1/2) I |omega|^2       [J]
    double normal_energy = 0.0;          // sum U(delta_law) over contacts [J]
    double tangential_energy = 0.0;      // sum (1/2) k_t |xi|^2         [J]
    double gravity_energy = 0.0;         // -sum m g·x                   [J]
    std::int64_t n_pair_contacts = 0;    // particle–particle contacts with delta_law > 0
    std::int64_t n_wall_contacts = 0;
    double max_overlap_ratio = 0.0;  // max geometric delta / min radius
};

Observables compute_observables(const Simulation& sim);

// Active contacts, flattened: particle–particle first (j >= 0), then particle–wall
// (j = -(wall + 1)).
struct ContactTable {
    std::vector<Index> i, j;         // (C)
    std::vector<double> force;       // (C x 3) force on i [N]
    std::vector<double> branch;      // (C x 3) l_c as in the stress [m]
    std::vector<double> normal;      // (C x 3) unit normal (j -> i) [-]
    std::vector<double> overlap;     // (C) geometric overlap [m]
    std::vector<double> correction;  // (C) multi-contact correction (both sides) [m]
};

ContactTable contact_table(const Simulation& sim);

}  // namespace mcdem
