// mcdem/materials.hpp — material constants and the mixing rules of the contact laws.
#pragma once

#include "mcdem/contact/normal.hpp"
#include "mcdem/types.hpp"

#include <cmath>
#include <string>

namespace mcdem {

struct Material {
    double youngs_modulus = 0.0;  // E  [Pa]
    double poisson_ratio = 0.0;   // nu [-], in [0, 0.5]
    double density = 0.0;         // rho [kg/m^3] (unused for walls)

    double shear_modulus() const { return youngs_modulus / (2.0 * (1.0 + poisson_ratio)); }

    void validate(const std::string& who) const {
        if (!(youngs_modulus > 0.0) || !std::isfinite(youngs_modulus))
            throw InputError(who + ": youngs_modulus must be finite and > 0");
        if (!(poisson_ratio >= 0.0 && poisson_ratio <= 0.5))
            throw InputError(who + ": poisson_ratio must be in [0, 0.5]");
        if (!(density >= 0.0) || !std::isfinite(density))
            throw InputError(who + ": density must be finite and >= 0");
    }
};

// E*, G* of two deformable bodies (Johnson 1985 eq. 4.22; Mindlin 1949 for G*).
inline PairMaterial mix(const Material& a, const Material& b) {
    PairMaterial m;
    m.e_eff = 1.0 / ((1.0 - a.poisson_ratio * a.poisson_ratio) / a.youngs_modulus +
                     (1.0 - b.poisson_ratio * b.poisson_ratio) / b.youngs_modulus);
    m.g_eff = 1.0 / ((2.0 - a.poisson_ratio) / a.shear_modulus() +
                     (2.0 - b.poisson_ratio) / b.shear_modulus());
    return m;
}

// E*, G* of a deformable body against a rigid one.
inline PairMaterial mix_rigid(const Material& a) {
    PairMaterial m;
    m.e_eff = a.youngs_modulus / (1.0 - a.poisson_ratio * a.poisson_ratio);
    m.g_eff = a.shear_modulus() / (2.0 - a.poisson_ratio);
    return m;
}

}  // namespace mcdem
