// mcdem/particles.hpp — structure-of-arrays particle state.
//
// Hot fields are touched by every step; warm ones by the force loop only; cold ones never by
// the step. All (N x 3) arrays are flat row-major std::vector<double> of length 3N so that
// Python gets zero-copy (N, 3) float64 views. A Simulation holds two of them: the user's
// (insertion order, never reordered, so a view row k is always particle k) and, while it
// sorts, a working copy in spatial order (simulation.hpp, "particle order").
#pragma once

#include "mcdem/types.hpp"

#include <cmath>
#include <cstdint>
#include <vector>

namespace mcdem {

struct Particles {
    // hot — (N x 3)
    std::vector<double> x;       // positions [m]
    std::vector<double> v;       // velocities [m/s]
    std::vector<double> omega;   // angular velocities [rad/s]
    std::vector<double> f;       // total force of the last evaluation [N]
    std::vector<double> torque;  // total torque of the last evaluation [N m]
    // warm — (N)
    std::vector<double> radius;          // [m]
    std::vector<double> mass;            // [kg]
    std::vector<double> inv_mass;        // [1/kg]
    std::vector<double> inv_inertia;     // 1/I, I = (2/5) m r^2 (solid sphere) [1/(kg m^2)]
    std::vector<std::int32_t> material;  // index into the material table
    // cold — (N)
    std::vector<std::int64_t> id;  // user id (LAMMPS atom id or 0..N-1)

    Index size() const { return static_cast<Index>(radius.size()); }

    void resize(Index n) {
        visit_fields(*this, *this,
                     [n](auto& field, auto&, int width) { field.resize(width * n, 0); });
    }

    // mass m of particle k (radius set): 1/m and 1/I of a solid sphere, I = (2/5) m r^2
    void set_mass(Index k, double m) {
        mass[k] = m;
        inv_mass[k] = 1.0 / m;
        inv_inertia[k] = 1.0 / (0.4 * m * radius[k] * radius[k]);
    }

    // Every field once, for the code that treats them alike (resizing, permuting):
    // visit(field of a, same field of b, width), width 3 for the (N x 3) arrays; A and B are
    // Particles or const Particles.
    template <class A, class B, class Visit>
    static void visit_fields(A& a, B& b, Visit&& visit) {
        visit(a.x, b.x, 3);
        visit(a.v, b.v, 3);
        visit(a.omega, b.omega, 3);
        visit(a.f, b.f, 3);
        visit(a.torque, b.torque, 3);
        visit(a.radius, b.radius, 1);
        visit(a.mass, b.mass, 1);
        visit(a.inv_mass, b.inv_mass, 1);
        visit(a.inv_inertia, b.inv_inertia, 1);
        visit(a.material, b.material, 1);
        visit(a.id, b.id, 1);
    }
};

// mass of a solid sphere of density rho and radius r [kg]: rho (4/3) pi r^3
inline double sphere_mass(double rho, double r) { return rho * (4.0 / 3.0) * M_PI * r * r * r; }

// A planar wall / platen: the half-space (x - point)·normal < 0 is solid. It is a contact
// partner of infinite mass and radius and goes through the same contact kernel as a particle.
struct Wall {
    Vec3 point = Vec3::Zero();     // a point of the plane [m] (moves with `velocity`)
    Vec3 normal = Vec3::UnitZ();   // unit normal pointing into the domain [-]
    Vec3 velocity = Vec3::Zero();  // prescribed translation velocity [m/s]
    std::int32_t material = -1;    // material index, -1 = rigid
};

}  // namespace mcdem
