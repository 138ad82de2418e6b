// mcdem/contact/model.hpp — one contact model = a normal law + restitution damping +
// optional tangential friction (+ optional multi-contact correction, multicontact.hpp),
// and the single kernel that composes them for one contact.
//
// Capability rules (checked once, in validate()):
//   * friction mu > 0 needs a tangential stiffness: Hertz uses Mindlin k_t = 8 G* sqrt(R* d),
//     Hooke uses k_t = tangential_ratio * k.
//   * friction == 0: no tangential history is allocated or computed, no torques.
#pragma once

#include "mcdem/contact/damping.hpp"
#include "mcdem/contact/normal.hpp"
#include "mcdem/contact/tangential.hpp"
#include "mcdem/types.hpp"

#include <cmath>
#include <string>

namespace mcdem {

struct ContactModelParams {
    NormalLawKind normal = NormalLawKind::hertz;
    double hooke_stiffness = 0.0;         // k [N/m] (Hooke only)
    double tangential_ratio = 2.0 / 7.0;  // k_t / k (Hooke only) [-]
    double restitution = 1.0;             // head-on coefficient of restitution e in (0, 1] [-]
    double friction = 0.0;                // Coulomb coefficient mu >= 0 [-]
    double tangential_damping = 1.0;      // multiplier of c_t relative to the normal form [-]

    bool has_friction() const { return friction > 0.0; }

    void validate() const {
        if (!(restitution > 0.0 && restitution <= 1.0))
            throw InputError("contact model: restitution must be in (0, 1], got " +
                             std::to_string(restitution));
        if (!(friction >= 0.0) || !std::isfinite(friction))
            throw InputError("contact model: friction must be finite and >= 0, got " +
                             std::to_string(friction));
        if (normal == NormalLawKind::hooke && !(hooke_stiffness > 0.0))
            throw InputError("contact model: Hooke stiffness must be > 0, got " +
                             std::to_string(hooke_stiffness));
        if (!(tangential_ratio >= 0.0))
            throw InputError("contact model: tangential_ratio must be >= 0");
        if (!(tangential_damping >= 0.0))
            throw InputError("contact model: tangential_damping must be >= 0");
    }
};

// Everything the kernel needs about one contact at this step.
struct ContactState {
    Vec3 n;            // unit normal, from j (or the wall) to i
    double delta;      // overlap fed to the normal law [m] (geometric + MC correction)
    Vec3 v_rel;        // velocity of i's contact point relative to j's [m/s]
    double r_eff;      // R* [m]
    double m_eff;      // m* [kg]
    PairMaterial mat;  // E*, G*
};

struct ContactResult {
    Vec3 force;        // total force on i [N] (j gets -force)
    double fn;         // signed normal force magnitude on i along n [N]
    double stiffness;  // normal tangent stiffness S_n [N/m] (for the dt guard)
};

// The one contact kernel: elastic normal law + damping + (Friction) tangential spring.
// `xi` is the tangential history (ignored when Friction is false).
template <class Law, bool Friction>
inline ContactResult contact_force(const Law& law, const ContactState& c, double zeta, double mu,
                                   double tangential_ratio, double tdamp, Vec3* xi, double dt) {
    const double s_n = law.stiffness(c.mat, c.r_eff, c.delta);
    const double c_n = zeta * std::sqrt(c.m_eff * s_n);
    const double v_n = c.v_rel.dot(c.n);
    const double fn = law.force(c.mat, c.r_eff, c.delta) - c_n * v_n;
    ContactResult out{fn * c.n, fn, s_n};
    if constexpr (Friction) {
        const double k_t = law.tangential_stiffness(c.mat, c.r_eff, c.delta, tangential_ratio);
        const double c_t = tdamp * zeta * std::sqrt(c.m_eff * k_t);
        const Vec3 v_t = c.v_rel - v_n * c.n;
        out.force += tangential_force(*xi, c.n, v_t, k_t, c_t, mu, std::abs(fn), dt).force;
    }
    return out;
}

}  // namespace mcdem
