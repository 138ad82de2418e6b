// mcdem/contact/normal.hpp — normal elastic contact laws (stateless kernels).
//
// Each law provides, for an overlap delta >= 0 [m] of a contact with effective radius
// R* [m] and effective modulus E* [Pa] (or a spring constant):
//   force(delta)     elastic normal force F(delta) [N]           (repulsive, >= 0)
//   energy(delta)    stored elastic energy U(delta) [J],  F = dU/d(delta)
//   stiffness(delta) tangent stiffness S = dF/d(delta) [N/m]  (drives damping and the dt guard)
// and the maps between the head-on restitution e and the damping ratio zeta of
// c_n = zeta sqrt(m* S_n) (damping.hpp), which depend only on the law's form, and
// from(ContactModelParams) building the law object (a template because model.hpp includes
// this file). The laws are listed once in contact/registry.hpp.
//
// Laws take `PairMaterial` (mixed material constants of the two bodies in contact) so that
// walls and particles go through the same kernels.
#pragma once

#include <cmath>

namespace mcdem {

// Mixed constants of one contact (particle–particle or particle–wall).
struct PairMaterial {
    double e_eff = 0.0;  // E* = [(1-nu_i^2)/E_i + (1-nu_j^2)/E_j]^-1            [Pa]
    double g_eff = 0.0;  // G* = [(2-nu_i)/G_i + (2-nu_j)/G_j]^-1, G = E/(2(1+nu)) [Pa]
};

// Hertz (1882): F = (4/3) E* sqrt(R*) delta^(3/2).  Johnson, Contact Mechanics (1985) §4.2.
struct HertzLaw {
    template <class Params>
    static HertzLaw from(const Params&) {
        return {};
    }
    static double force(const PairMaterial& m, double r_eff, double delta) {
        return (4.0 / 3.0) * m.e_eff * std::sqrt(r_eff * delta) * delta;
    }
    // U = (8/15) E* sqrt(R*) delta^(5/2)
    static double energy(const PairMaterial& m, double r_eff, double delta) {
        return (8.0 / 15.0) * m.e_eff * std::sqrt(r_eff * delta) * delta * delta;
    }
    // S = 2 E* sqrt(R* delta) = 2 E* a, a the contact radius
    static double stiffness(const PairMaterial& m, double r_eff, double delta) {
        return 2.0 * m.e_eff * std::sqrt(r_eff * delta);
    }
    // Mindlin (1949) no-slip tangential stiffness k_t = 8 G* sqrt(R* delta).
    static double tangential_stiffness(const PairMaterial& m, double r_eff, double delta,
                                       double /*tangential_ratio*/) {
        return 8.0 * m.g_eff * std::sqrt(r_eff * delta);
    }
    // In units delta0 = (m* v0^2 / K)^(2/5), T = delta0/v0, K = (4/3)E* sqrt(R*), the damped
    // collision is x'' = -x^(3/2) - zeta sqrt(3/2) x^(1/4) x', x(0) = 0, x'(0) = 1, independent
    // of v0, m*, E*, R*: e(zeta) = -x'(t_end) is integrated numerically (restitution.cpp) and
    // inverted by bisection (cached per e).
    static double restitution(double zeta);
    static double damping_ratio(double e);
};

// Linear spring (Hooke): F = k delta with a constant spring constant k [N/m].
// Tangential spring k_t = tangential_ratio * k (2/7 by default: equal normal and tangential
// oscillation periods for a solid sphere, Shäfer, Dippel & Wolf, J. Phys. I 6 (1996) 5).
struct HookeLaw {
    double k = 0.0;  // [N/m]
    template <class Params>
    static HookeLaw from(const Params& p) {
        return {p.hooke_stiffness};
    }
    double force(const PairMaterial&, double, double delta) const { return k * delta; }
    double energy(const PairMaterial&, double, double delta) const {
        return 0.5 * k * delta * delta;
    }
    double stiffness(const PairMaterial&, double, double) const { return k; }
    double tangential_stiffness(const PairMaterial&, double, double,
                                double tangential_ratio) const {
        return tangential_ratio * k;
    }
    // The linear damped oscillator (closed forms): zeta = 2|ln e| / sqrt(ln^2 e + pi^2) and
    // e = exp(-pi xi / sqrt(1 - xi^2)), xi = zeta/2 (e = 0 when overdamped, xi >= 1).
    static double damping_ratio(double e) {
        const double le = std::log(e);
        return 2.0 * -le / std::sqrt(le * le + M_PI * M_PI);
    }
    static double restitution(double zeta) {
        const double xi = 0.5 * zeta;
        if (xi >= 1.0) return 0.0;
        return std::exp(-M_PI * xi / std::sqrt(1.0 - xi * xi));
    }
};

}  // namespace mcdem
