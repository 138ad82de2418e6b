// mcdem/energy.hpp — the energy ledger: the work every force does, integrated over the run.
//
// With peculiar velocities v' = v - u(y) e_x (u = shear_rate (y - y_lo), the Lees–Edwards
// stream; u = 0 without shear) Newton's equations give, exactly in continuous time,
//
//   d/dt (K' + K_rot) =  sum_c f_c · w_c                          contact power
//                      - shear_rate ( sum_c f_c,x l_c,y + sum_i m_i v'_i,x v'_i,y )   shear
//                      + sum_(i,wall) f · (v_wall - u(y_i) e_x)     walls driving
//                      + sum_i m_i g · v'_i                         gravity
//                      - eta sum_i (m_i |v'_i|^2 + I_i |omega_i|^2)  background drag
//
// K' = sum m |v'|^2 / 2, K_rot = sum I |omega|^2 / 2; for a pair contact c = (i, j): f_c the
// force on i, l_c = x_i - x_j (minimum image), w_c the velocity of i's contact point relative
// to j's (image velocity included, lever arms r - delta/2 as in the force stage); for a wall
// contact l = h n and w = v_i - v_wall - h omega_i x n. (Planar Couette flow has
// dv'/dt = F/m - shear_rate v_y e_x, so lab-frame Newton and SLLOD coincide and the shear term
// is -shear_rate V P_xy with the full pressure tensor: Evans & Morriss, Statistical Mechanics of
// Nonequilibrium Liquids, 2nd ed. (2008), the SLLOD equations.) The contact power splits per
// contact into
//   normal elastic   F(delta_law) w_n      (F the normal law at the overlap it was fed, MC
//                                           correction included)
//   normal damping   (f_n - F) w_n         (restitution damping, <= 0)
//   tangential       f_t · w_t             (spring, slip and tangential damping together)
// with w_n = w · n, w_t = w - w_n n, f_n = f · n, f_t = f - f_n n.
//
// Integrals and consistency: every rate is evaluated on the synchronous state of each step
// (positions, forces and velocities after the second kick) and integrated by the trapezoid
// rule. For velocity Verlet sum_n dt F_n · v_n reproduces the kinetic-energy change up to a
// bounded end term O(dt^2 F^2 / m) (Hairer, Lubich & Wanner, Geometric Numerical Integration,
// 2nd ed. (2006): velocity Verlet is the Stormer–Verlet scheme), so the ledger's "residual"
// (K' + K_rot change minus the sum of the works) measures only that and round-off: it is a
// check of the ledger itself, not of the physics.
//
// What the works say (Simulation.energy_balance in Python):
//   input       = shear + walls + gravity
//   dissipation = -(normal damping + drag) - (tangential + Delta U_t)
//   mc_work     = normal elastic + Delta U_n   (0 for a conservative normal law: Hertz, Hooke;
//                 for the multi-contact models the work their correction does, the heating
//                 of a lagged or switching closure)
//   input + mc_work = dissipation + Delta(K' + K_rot) + Delta(U_n + U_t)
// with U_n, U_t the stored energies of observables.hpp. Editing the state from outside
// (positions, velocities, radii, removing particles) changes energies without work: the
// ledger then no longer balances across the edit.
#pragma once

#include <array>
#include <cstdint>

namespace mcdem {

// The accumulated works, in this order everywhere (bindings, checkpoint).
enum LedgerTerm : int {
    kNormalElastic = 0,  // [J]
    kNormalDamping,
    kTangential,
    kShearContact,  // -shear_rate sum f_x l_y, integrated
    kShearKinetic,  // -shear_rate sum m v'_x v'_y, integrated
    kWalls,
    kGravity,
    kDrag,
    kLedgerTerms
};

// The energies at the start of the ledger (Delta = now - start).
enum LedgerEnergy : int {
    kStartKinetic = 0,  // K' [J]
    kStartRotational,
    kStartNormal,  // U_n
    kStartTangential,
    kStartGravity,
    kLedgerEnergies
};

struct EnergyLedger {
    bool on = false;
    std::array<double, kLedgerTerms> work{};  // accumulated works [J]
    std::array<double, kLedgerTerms> rate{};  // rates at the last synchronous state [W]
    std::array<double, kLedgerEnergies> start{};
    double start_time = 0.0;  // [s]
    std::int64_t start_step = 0;

    // Flattened for the checkpoint: work, rate, start, start_time, start_step.
    static constexpr std::size_t kFlat = 2 * kLedgerTerms + kLedgerEnergies + 2;
};

}  // namespace mcdem
