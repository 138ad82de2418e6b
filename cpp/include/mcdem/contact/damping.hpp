// mcdem/contact/damping.hpp — restitution-based viscous damping (stateless kernels).
//
// Normal damping force on i: F_d = -c_n v_n, with v_n = (v_i - v_j)·n at the contact point
// and   c_n = zeta * sqrt(m* S_n(delta)),   S_n = dF/d(delta) of the normal law.
// Tangential damping c_t = zeta * sqrt(m* k_t) (same form, LIGGGHTS/Tsuji style).
//
// This is the functional form of Tsuji et al., Powder Technol. 71 (1992) 239 and of LIGGGHTS
// `model hertz` (c_n = 2 sqrt(5/6) |beta| sqrt(S_n m*)), but zeta is chosen so that the
// head-on restitution coefficient of an isolated collision equals the requested e EXACTLY
// (not through the linear-spring beta(e) approximation that LIGGGHTS applies to Hertz). The
// map depends only on the form of the normal law; each law carries its own
// (Law::damping_ratio, Law::restitution in contact/normal.hpp: closed form for Hooke, the
// reduced Hertz collision integrated once for Hertz).
// The damping force is not clipped: at the very end of a contact the total normal force may
// be slightly attractive, exactly as in LIGGGHTS/LAMMPS without `limit_damping`; the exact
// e(zeta) map above is computed with that same (unclipped) law.
#pragma once

#include "mcdem/contact/registry.hpp"

namespace mcdem {

// Damping ratio zeta for a requested restitution e in (0, 1]; e = 1 gives 0.
double damping_ratio_from_restitution(NormalLawKind law, double restitution);

// Restitution of a head-on collision for damping ratio zeta (inverse of the above).
double restitution_from_damping_ratio(NormalLawKind law, double zeta);

}  // namespace mcdem
