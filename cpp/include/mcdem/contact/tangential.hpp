// mcdem/contact/tangential.hpp — tangential history spring with a Coulomb cap (stateless).
//
// The per-contact history xi [m] is the accumulated tangential displacement ("shear history"
// of LAMMPS/LIGGGHTS). Each step (Cundall & Strack, Geotechnique 29 (1979) 47; the
// objectivity correction of LAMMPS `pair granular`):
//   1. rotate xi into the current tangent plane, keeping its length:
//        xi <- (xi - (xi·n) n) * |xi| / |xi - (xi·n) n|
//   2. accumulate the tangential slip:   xi <- xi + v_t dt
//   3. trial force:                      F_t = -k_t xi - c_t v_t
//   4. Coulomb cap: if |F_t| > mu |F_n|: F_t <- mu |F_n| F_t/|F_t| and the spring is reset to
//      the value consistent with the capped force, xi = -(F_t + c_t v_t)/k_t  (sliding).
// Units: k_t [N/m], c_t [kg/s], v_t [m/s], dt [s], forces [N].
#pragma once

#include "mcdem/types.hpp"

#include <cmath>

namespace mcdem {

struct TangentialResult {
    Vec3 force;    // tangential force on i [N]
    bool sliding;  // the Coulomb cap is active
};

inline TangentialResult tangential_force(Vec3& xi, const Vec3& n, const Vec3& v_t, double k_t,
                                         double c_t, double mu, double fn_abs, double dt) {
    const double xi_norm = xi.norm();
    if (xi_norm > 0.0) {
        xi -= xi.dot(n) * n;
        const double proj = xi.norm();
        if (proj > 0.0) xi *= xi_norm / proj;
    }
    xi += v_t * dt;
    Vec3 ft = -k_t * xi - c_t * v_t;
    const double ft_abs = ft.norm();
    const double cap = mu * fn_abs;
    bool sliding = false;
    if (ft_abs > cap) {
        sliding = true;
        ft *= (ft_abs > 0.0 ? cap / ft_abs : 0.0);
        if (k_t > 0.0) xi = -(ft + c_t * v_t) / k_t;
        else xi.setZero();
    }
    return {ft, sliding};
}

}  // namespace mcdem
