// The energy ledger (mcdem/energy.hpp): the rates of every work term on the synchronous state
// of a step, and their trapezoid integral. Two deterministic block sums (parallel.hpp), over
// the neighbour-list pairs and over the particles in internal order: bit-identical for any
// thread count.
#include "mcdem/energy.hpp"
#include "mcdem/contact/registry.hpp"
#include "mcdem/observables.hpp"
#include "mcdem/parallel.hpp"
#include "mcdem/simulation.hpp"

namespace mcdem {

namespace {

// One contact's power f · w split into normal elastic, normal damping and tangential; f_el the
// normal law at the overlap the force stage fed it, fn the signed normal force it stored.
void split_power(const Vec3& f, double fn, double f_el, const Vec3& n, const Vec3& w, double* a) {
    const double wn = w.dot(n);
    a[kNormalElastic] += f_el * wn;
    a[kNormalDamping] += (fn - f_el) * wn;
    a[kTangential] += f.dot(w) - fn * wn;
}

bool zero_row(const std::vector<double>& v, std::size_t k) {
    return v[3 * k] == 0.0 && v[3 * k + 1] == 0.0 && v[3 * k + 2] == 0.0;
}

template <class Law>
std::array<double, kLedgerTerms> ledger_rates(const Simulation& s, const Law& law) {
    const Particles& P = s.working_particles();
    const NeighborList& nl = s.neighbors();
    const Box& box = s.box();
    const bool mc = s.multicontact().enabled;
    const std::vector<double>& pf = s.pair_force();
    const std::vector<double>& corr = s.pair_correction();
    const Index np = nl.n_pairs();
    const bool cons = s.mc_conservative();
    const double* cj = cons ? s.mc_conjugate().data() : nullptr;
    double pair[kLedgerTerms], part[kLedgerTerms];
    parallel::block_sum<kLedgerTerms>(
        np,
        [&](std::int64_t qq, double* a) {
            const Index q = static_cast<Index>(qq);
            if (cons) {
                // the conservative closure's three-body forces: F (neighbour) and -F (centre)
                // per side, power F . (v_neighbour - v_centre), elastic; the shear term of the
                // lever x_neighbour - x_centre = -+ d
                const Simulation::PairGeom g = s.pair_geometry(q);
                const Vec3 df = row3(cj, 2 * q + 1) - row3(cj, 2 * q);
                a[kNormalElastic] += df.dot(g.dv);
                a[kShearContact] -= box.shear_rate * df[0] * g.d[1];
            }
            if (zero_row(pf, q) && s.pair_fn()[q] == 0.0) return;  // open (clear_pair)
            const Simulation::PairGeom g = s.pair_geometry(q);
            const Index i = nl.i[q], j = nl.j[q];
            const double ri = P.radius[i], rj = P.radius[j];
            const double dl = g.delta + (mc ? corr[2 * q] + corr[2 * q + 1] : 0.0);
            const double f_el =
                dl > 0.0 ? law.force(s.pair_material(i, j), ri * rj / (ri + rj), dl) : 0.0;
            const Vec3 w = g.dv - ((ri - 0.5 * g.delta) * row3(P.omega.data(), i) +
                                   (rj - 0.5 * g.delta) * row3(P.omega.data(), j))
                                      .cross(g.n);
            const Vec3 f = row3(pf.data(), q);
            split_power(f, s.pair_fn()[q], f_el, g.n, w, a);
            a[kShearContact] -= box.shear_rate * f[0] * g.d[1];
        },
        pair);
    const int nw = static_cast<int>(s.walls().size());
    const std::vector<double>& wf = s.wall_contact_force();
    const Vec3 grav = s.gravity();
    const double eta = s.background_damping();
    parallel::block_sum<kLedgerTerms>(
        P.size(),
        [&](std::int64_t kk, double* a) {
            const Index k = static_cast<Index>(kk);
            const Vec3 x = row3(P.x.data(), k), om = row3(P.omega.data(), k);
            const double u = box.stream_velocity(x[1]);
            Vec3 vp = row3(P.v.data(), k);
            vp[0] -= u;
            const double m = P.mass[k];
            a[kShearKinetic] -= box.shear_rate * m * vp[0] * vp[1];
            a[kGravity] += m * grav.dot(vp);
            if (eta > 0.0)
                a[kDrag] -= eta * (m * vp.squaredNorm() + om.squaredNorm() / P.inv_inertia[k]);
            for (int wi = 0; wi < nw; ++wi) {
                const std::size_t sl = static_cast<std::size_t>(k) * nw + wi;
                if (zero_row(wf, sl) && s.wall_fn()[sl] == 0.0) continue;
                const Wall& wl = s.walls()[wi];
                const double h = (x - wl.point).dot(wl.normal);
                const double dl = P.radius[k] - h + (mc ? s.wall_correction()[sl] : 0.0);
                const double f_el =
                    dl > 0.0 ? law.force(s.wall_material(k, wi), P.radius[k], dl) : 0.0;
                const Vec3 f = row3(wf.data(), static_cast<Index>(sl));
                Vec3 v_wall = wl.velocity;
                v_wall[0] -= u;  // the wall's velocity relative to the local stream
                const Vec3 w = row3(P.v.data(), k) - wl.velocity - (h * om).cross(wl.normal);
                split_power(f, s.wall_fn()[sl], f_el, wl.normal, w, a);
                a[kWalls] += f.dot(v_wall);
            }
        },
        part);
    std::array<double, kLedgerTerms> r{};
    for (int t = 0; t < kLedgerTerms; ++t) r[t] = pair[t] + part[t];
    return r;
}

std::array<double, kLedgerTerms> rates_of(const Simulation& s) {
    return with_normal_law(s.model(), [&](const auto& law) { return ledger_rates(s, law); });
}

}  // namespace

void Simulation::set_energy_tracking(bool on) {
    ledger_ = EnergyLedger{};
    if (!on || p_.size() == 0) {
        ledger_.on = on;
        return;
    }
    if (forces_valid_) pull();  // the views may have changed velocities since the run
    else evaluate_forces();
    ledger_.on = true;
    ledger_.rate = rates_of(*this);
    const Observables o = compute_observables(*this);
    ledger_.start = {o.kinetic_energy, o.rotational_energy, o.normal_energy, o.tangential_energy,
                     o.gravity_energy};
    ledger_.start_time = time_;
    ledger_.start_step = step_;
}

void Simulation::accumulate_energy() {
    const std::array<double, kLedgerTerms> r = rates_of(*this);
    for (int t = 0; t < kLedgerTerms; ++t) {
        ledger_.work[t] += 0.5 * dt_ * (ledger_.rate[t] + r[t]);
        ledger_.rate[t] = r[t];
    }
}

}  // namespace mcdem
