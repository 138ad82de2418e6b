#include "mcdem/observables.hpp"

#include "mcdem/contact/registry.hpp"
#include "mcdem/parallel.hpp"

#include <algorithm>
#include <cmath>

namespace mcdem {

namespace {
// Named slots of the two deterministic block sums (parallel::block_sum).
// Over the contact pairs: sum_q d_q (x) f_q, the normal and tangential elastic energies, the count.
enum PairSlot : int {
    kPairVirial = 0,
    kPairNormalEnergy = 9,
    kPairTangentialEnergy,
    kPairCount,
    kPairSlots
};
// Over the particles (user order): sum m v'(x)v' (v' peculiar), the wall contacts' l (x) f, the
// kinetic, rotational and gravitational energies, the wall contacts' energies and count.
enum ParticleSlot : int {
    kKineticVirial = 0,
    kWallVirial = 9,
    kKinetic = 18,
    kRotational,
    kGravity,
    kWallNormalEnergy,
    kWallTangentialEnergy,
    kWallCount,
    kParticleSlots
};

// The pair contacts: the branch vector d = x_i - x_j (minimum image) times the force on i (and,
// conservative multi-contact closure, the lever of its three-body forces), the normal law's
// energy at the effective overlap, the tangential spring's energy.
template <class Law>
void pair_sums(const Simulation& s, const Law& law, double* acc) {
    const Particles& w = s.working_particles();  // the pairs' (internal) numbering
    const NeighborList& nl = s.neighbors();
    const Index np = nl.n_pairs();
    const bool fr = s.model().has_friction(), mc = s.multicontact().enabled;
    const double ktr = s.model().tangential_ratio;
    const std::vector<double>& pf = s.pair_force();
    const std::vector<double>& corr = s.pair_correction();
    const bool cons = s.mc_conservative();
    const double* cj = cons ? s.mc_conjugate().data() : nullptr;
    parallel::block_sum<kPairSlots>(
        np,
        [&](std::int64_t q, double* a) {
            if (q >= np || nl.offsets.empty()) return;
            const Simulation::PairGeom g = s.pair_geometry(static_cast<Index>(q));
            if (cons) {  // the three-body forces: (x_neighbour - x_centre) (x) F per side
                const Vec3 df =
                    row3(cj, static_cast<Index>(2 * q + 1)) - row3(cj, static_cast<Index>(2 * q));
                for (int r = 0; r < 3; ++r)
                    for (int c = 0; c < 3; ++c) a[kPairVirial + 3 * r + c] += g.d[r] * df[c];
            }
            const double dl = g.delta + (mc ? corr[2 * q] + corr[2 * q + 1] : 0.0);
            if (!(dl > 0.0)) return;
            const Vec3 f = row3(pf.data(), static_cast<Index>(q));
            for (int r = 0; r < 3; ++r)
                for (int c = 0; c < 3; ++c) a[kPairVirial + 3 * r + c] += g.d[r] * f[c];
            const Index i = nl.i[q], j = nl.j[q];
            const double r_eff = w.radius[i] * w.radius[j] / (w.radius[i] + w.radius[j]);
            const PairMaterial m = s.pair_material(i, j);
            a[kPairNormalEnergy] += law.energy(m, r_eff, dl);
            if (fr) {
                const double kt = law.tangential_stiffness(m, r_eff, dl, ktr);
                const Vec3 xi = row3(s.pair_history().data(), static_cast<Index>(q));
                a[kPairTangentialEnergy] += 0.5 * kt * xi.squaredNorm();
            }
            a[kPairCount] += 1.0;
        },
        acc);
}

// The particles in the user's order: kinetic virial and energies (velocities relative to the
// Lees-Edwards stream), and each wall contact: lever l = h n (centre to wall plane) times the
// force, energies, count.
template <class Law>
void particle_sums(const Simulation& s, const Law& law, double* acc) {
    const Particles& p = s.particles();  // the user's order (current velocities)
    const Box& box = s.box();
    const bool fr = s.model().has_friction(), mc = s.multicontact().enabled;
    const double ktr = s.model().tangential_ratio;
    const int nw = static_cast<int>(s.walls().size());
    const std::vector<double>& wf = s.wall_contact_force();
    const std::vector<double>& wc = s.wall_correction();
    const Vec3 g = s.gravity();
    parallel::block_sum<kParticleSlots>(
        p.size(),
        [&](std::int64_t kk, double* a) {
            const Index k = static_cast<Index>(kk);
            const std::size_t slot0 = static_cast<std::size_t>(s.to_internal(k)) * nw;
            Vec3 v = row3(p.v.data(), k);
            const Vec3 x = row3(p.x.data(), k);
            v[0] -= box.stream_velocity(x[1]);
            const double m = p.mass[k];
            for (int r = 0; r < 3; ++r)
                for (int c = 0; c < 3; ++c) a[kKineticVirial + 3 * r + c] += m * v[r] * v[c];
            a[kKinetic] += 0.5 * m * v.squaredNorm();
            a[kRotational] += 0.5 / p.inv_inertia[k] * row3(p.omega.data(), k).squaredNorm();
            a[kGravity] += -m * g.dot(x);
            for (int w = 0; w < nw; ++w) {
                const std::size_t s2 = slot0 + w;
                const Wall& wl = s.walls()[w];
                const double h = (x - wl.point).dot(wl.normal);
                const double dl = p.radius[k] - h + (mc ? wc[s2] : 0.0);
                if (!(dl > 0.0)) continue;
                const Vec3 f = row3(wf.data(), static_cast<Index>(s2));
                const Vec3 l = h * wl.normal;
                for (int r = 0; r < 3; ++r)
                    for (int c = 0; c < 3; ++c) a[kWallVirial + 3 * r + c] += l[r] * f[c];
                const PairMaterial pm = s.wall_material(s.to_internal(k), w);
                a[kWallNormalEnergy] += law.energy(pm, p.radius[k], dl);
                if (fr) {
                    const double kt = law.tangential_stiffness(pm, p.radius[k], dl, ktr);
                    const Vec3 xi = row3(s.wall_history().data(), static_cast<Index>(s2));
                    a[kWallTangentialEnergy] += 0.5 * kt * xi.squaredNorm();
                }
                a[kWallCount] += 1.0;
            }
        },
        acc);
}

template <class Law>
Observables observe(const Simulation& sim, const Law& law) {
    double acc[kPairSlots], accp[kParticleSlots];
    pair_sums(sim, law, acc);
    particle_sums(sim, law, accp);
    Observables o;
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) {
            o.virial_contact(r, c) = acc[kPairVirial + 3 * r + c];
            o.virial_kinetic(r, c) = accp[kKineticVirial + 3 * r + c];
            o.virial_contact(r, c) += accp[kWallVirial + 3 * r + c];
        }
    o.normal_energy = acc[kPairNormalEnergy] + accp[kWallNormalEnergy];
    if (sim.mc_conservative()) o.normal_energy += sim.mc_closure_energy();
    o.tangential_energy = acc[kPairTangentialEnergy] + accp[kWallTangentialEnergy];
    o.n_pair_contacts = static_cast<std::int64_t>(acc[kPairCount]);
    o.kinetic_energy = accp[kKinetic];
    o.rotational_energy = accp[kRotational];
    o.gravity_energy = accp[kGravity];
    o.n_wall_contacts = static_cast<std::int64_t>(accp[kWallCount]);
    o.max_overlap_ratio = sim.diagnostics().max_overlap_ratio;
    return o;
}
}  // namespace

Observables compute_observables(const Simulation& sim) {
    return with_normal_law(sim.model(), [&](const auto& law) { return observe(sim, law); });
}

ContactTable contact_table(const Simulation& sim) {
    ContactTable t;
    const Particles& p = sim.particles();
    const NeighborList& nl = sim.neighbors();
    const bool mc = sim.multicontact().enabled;
    const std::vector<double>& corr = sim.pair_correction();
    // pair contacts in the user's numbering, (a, b) with a < b: a pair the internal order
    // reverses has its force, branch and normal negated (exact)
    struct Row {
        Index a, b, q;
        bool flip;
    };
    std::vector<Row> rows;
    for (Index q = 0; q < nl.n_pairs(); ++q) {
        const Simulation::PairGeom g = sim.pair_geometry(q);
        const double c = mc ? corr[2 * q] + corr[2 * q + 1] : 0.0;
        if (!(g.delta + c > 0.0)) continue;
        const Index a = sim.to_user(nl.i[q]), b = sim.to_user(nl.j[q]);
        rows.push_back(a < b ? Row{a, b, q, false} : Row{b, a, q, true});
    }
    if (!sim.order().empty())  // the list's (i, j) order is the user's order already otherwise
        std::sort(rows.begin(), rows.end(), [](const Row& x, const Row& y) {
            return x.a < y.a || (x.a == y.a && x.b < y.b);
        });
    for (const Row& r : rows) {
        const Simulation::PairGeom g = sim.pair_geometry(r.q);
        const double sgn = r.flip ? -1.0 : 1.0;
        t.i.push_back(r.a);
        t.j.push_back(r.b);
        for (int a = 0; a < 3; ++a) {
            t.force.push_back(sgn * sim.pair_force()[3 * r.q + a]);
            t.branch.push_back(sgn * g.d[a]);
            t.normal.push_back(sgn * g.n[a]);
        }
        t.overlap.push_back(g.delta);
        t.correction.push_back(mc ? corr[2 * r.q] + corr[2 * r.q + 1] : 0.0);
    }
    const int nw = static_cast<int>(sim.walls().size());
    for (Index k = 0; k < p.size(); ++k) {  // user order
        const Vec3 x = row3(p.x.data(), k);
        const std::size_t slot0 = static_cast<std::size_t>(sim.to_internal(k)) * nw;
        for (int w = 0; w < nw; ++w) {
            const std::size_t s = slot0 + w;
            const Wall& wl = sim.walls()[w];
            const double h = (x - wl.point).dot(wl.normal);
            const double c = mc ? sim.wall_correction()[s] : 0.0;
            if (!(p.radius[k] - h + c > 0.0)) continue;
            t.i.push_back(k);
            t.j.push_back(-(w + 1));
            for (int a = 0; a < 3; ++a) {
                t.force.push_back(sim.wall_contact_force()[3 * s + a]);
                t.branch.push_back(h * wl.normal[a]);
                t.normal.push_back(wl.normal[a]);
            }
            t.overlap.push_back(p.radius[k] - h);
            t.correction.push_back(c);
        }
    }
    return t;
}

}  // namespace mcdem
