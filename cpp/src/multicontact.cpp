// The multi-contact aggregation stage (see mcdem/multicontact.hpp for the physics).
#include "mcdem/multicontact.hpp"

#include "mcdem/parallel.hpp"
#include "mcdem/simulation.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace mcdem {

namespace {
// One contact of a particle, seen from that particle (per-thread scratch, reused).
struct Incident {
    Vec3 n;         // inward unit normal
    Vec3 cp;        // contact point relative to the particle centre [m]
    double src;     // -gamma (1+nu) F / (2 pi E) of this contact as a source (0: no force) [m]
    double a;       // contact patch radius (regularises d -> 0) [m]
    double w;       // accumulated correction of this contact as a target [m]
    double* slot;   // where this side's correction goes
};

// Boussinesq bracket  (n_k.u)(n_c.u) + (3-4nu) n_k.n_c - (1-2nu)(n_k.n_c + n_c.u)/(1 + n_k.u)
// with the denominator floored (see multicontact.hpp); the last term is skipped when k2 = 0.
inline double bracket(double a, double b, double c, double k1, double k2) {
    double v = a * b + k1 * c;
    if (k2 != 0.0) v -= k2 * (c + b) / std::max(1.0 + a, kMinDenominator);
    return v;
}
}  // namespace

template <class Law>
void Simulation::multicontact_stage(const Law& law) {
    const Index np = nl_.n_pairs();
    // geometry of every pair: n (3), delta (1), v_n (1)
#pragma omp parallel for schedule(static) if (np >= parallel::kParallelMin)
    for (Index q = 0; q < np; ++q) {
        const PairGeom g = pair_geometry(q);
        double* o = &pair_geo_[5 * q];
        o[0] = g.n[0]; o[1] = g.n[1]; o[2] = g.n[2];
        o[3] = g.delta;
        o[4] = g.dv.dot(g.n);
    }
    if (mc_.mode == MCMode::explicit_lag) {
        mc_aggregate(pair_fn_.data(), wall_fn_.data());
        return;
    }
    // implicit: Jacobi fixed point F <- f(delta + K F), started from the last step's forces
    const std::size_t nwc = wall_fn_.size();
    mc_scratch_.resize(2 * (np + nwc));
    double* f_it = mc_scratch_.data();
    double* f_new = f_it + np + nwc;
    std::copy(pair_fn_.begin(), pair_fn_.end(), f_it);
    std::copy(wall_fn_.begin(), wall_fn_.end(), f_it + np);
    double res = 0.0;
    Index worst = -1;
    int it = 0;
    for (; it < mc_.max_iterations; ++it) {
        mc_aggregate(f_it, f_it + np);
        const double fmax = mc_normal_forces(law, f_new, f_new + np, worst);
        double dmax = 0.0;
        for (std::size_t q = 0; q < np + nwc; ++q) dmax = std::max(dmax, std::abs(f_new[q] - f_it[q]));
        res = fmax > 0.0 ? dmax / fmax : 0.0;
        for (std::size_t q = 0; q < np + nwc; ++q) f_it[q] += mc_.relaxation * (f_new[q] - f_it[q]);
        if (res <= mc_.tolerance) { ++it; break; }
        if (!std::isfinite(res)) break;
    }
    diag_.implicit_residual = res;
    diag_.implicit_iterations = it;
    if (!(res <= mc_.tolerance)) {
        std::ostringstream s;
        s << "implicit multi-contact fixed point did not converge at step " << step_ << " after "
          << it << " iterations (relative residual " << res << " > tolerance " << mc_.tolerance
          << "): the multi-contact law has no equilibrium here (runaway). Largest change at pair "
          << worst;
        Index a = -1, b = -1;
        if (worst >= 0 && worst < np) {
            a = nl_.i[worst];
            b = nl_.j[worst];
            s << " = particles " << a << " (id " << p_.id[a] << ") and " << b << " (id " << p_.id[b] << ")";
        } else if (worst >= np) {
            const Index nw = static_cast<Index>(walls_.size());
            a = (worst - np) / nw;
            b = -((worst - np) % nw + 1);
            s << " = particle " << a << " (id " << p_.id[a] << ") and wall " << (-b - 1);
        }
        s << ". Use the advanced model (MultiContact(mpr=...)), a smaller load step, or relaxation < 1.";
        throw SimulationError(s.str(), step_, a, b, "multicontact");
    }
    mc_aggregate(f_it, f_it + np);
}

template <class Law>
double Simulation::mc_normal_forces(const Law& law, double* fn_pair, double* fn_wall,
                                    Index& worst) const {
    const Index np = nl_.n_pairs();
    const Index n = p_.size();
    const int nw = static_cast<int>(walls_.size());
    const double zeta = zeta_;
    double fmax = 0.0;
#pragma omp parallel for schedule(static) reduction(max : fmax) if (np >= parallel::kParallelMin)
    for (Index q = 0; q < np; ++q) {
        const Index i = nl_.i[q], j = nl_.j[q];
        const double* g = &pair_geo_[5 * q];
        const double de = g[3] + pair_corr_[2 * q] + pair_corr_[2 * q + 1];
        double f = 0.0;
        if (de > 0.0) {
            const double ri = p_.radius[i], rj = p_.radius[j];
            const double r_eff = ri * rj / (ri + rj);
            const double m_eff = p_.mass[i] * p_.mass[j] / (p_.mass[i] + p_.mass[j]);
            const PairMaterial mat = pair_mat_[p_.material[i] * materials_.size() + p_.material[j]];
            const double s_n = law.stiffness(mat, r_eff, de);
            f = law.force(mat, r_eff, de) - zeta * std::sqrt(m_eff * s_n) * g[4];
        }
        fn_pair[q] = f;
        fmax = std::max(fmax, std::abs(f));
    }
#pragma omp parallel for schedule(static) reduction(max : fmax) if (n >= parallel::kParallelMin)
    for (Index k = 0; k < n; ++k) {
        const Vec3 xk = row3(p_.x.data(), k), vk = row3(p_.v.data(), k);
        for (int w = 0; w < nw; ++w) {
            const std::size_t s = static_cast<std::size_t>(k) * nw + w;
            const Wall& wl = walls_[w];
            const double de = p_.radius[k] - (xk - wl.point).dot(wl.normal) + wall_corr_[s];
            double f = 0.0;
            if (de > 0.0) {
                const PairMaterial mat = wall_mat_[p_.material[k] * nw + w];
                const double s_n = law.stiffness(mat, p_.radius[k], de);
                f = law.force(mat, p_.radius[k], de) -
                    zeta * std::sqrt(p_.mass[k] * s_n) * (vk - wl.velocity).dot(wl.normal);
            }
            fn_wall[s] = f;
            fmax = std::max(fmax, std::abs(f));
        }
    }
    // worst changer (diagnosis only; serial argmax is deterministic)
    worst = -1;
    double best = -1.0;
    const double* f_it = mc_scratch_.data();
    for (Index q = 0; q < np; ++q) {
        const double d = std::abs(fn_pair[q] - f_it[q]);
        if (d > best) { best = d; worst = q; }
    }
    for (std::size_t s = 0; s < static_cast<std::size_t>(n) * nw; ++s) {
        const double d = std::abs(fn_wall[s] - f_it[np + s]);
        if (d > best) { best = d; worst = np + static_cast<Index>(s); }
    }
    return fmax;
}

void Simulation::mc_aggregate(const double* fn_pair, const double* fn_wall) {
    const Index n = p_.size();
    const Index np = nl_.n_pairs();
    const int nw = static_cast<int>(walls_.size());
    const MultiContactParams mc = mc_;
    const bool adv = mc.advanced();
    const bool combined = adv && mc.side == MprSide::combined;
    const double gamma = mc.gamma;
    // depth of the contact point below the undeformed surface, per unit overlap
    const double lens = mc.contact_points == MCContactPoints::lens ? 1.0 : 0.0;
    auto exceeds = [&](double w, double dmax) {
        return mc.sign == MprSign::absolute ? std::abs(w) > dmax : w > dmax;
    };
    auto limit = [&](double w, double dmax) {  // value of a correction that exceeds dmax
        if (mc.action == MprAction::fallback) return 0.0;
        return w > 0.0 ? dmax : -dmax;
    };
    const int nth = parallel::max_threads();
    std::vector<double> mx(nth, 0.0);
    std::vector<Index> mx_k(nth, -1);
    std::vector<std::int64_t> switched(nth, 0);
#pragma omp parallel num_threads(nth) if (n >= parallel::kParallelMin)
    {
        std::vector<Incident> inc;
        inc.reserve(64);
        double my_mx = 0.0;
        Index my_k = -1;
        std::int64_t my_sw = 0;
#pragma omp for schedule(dynamic, 64)
        for (Index k = 0; k < n; ++k) {
            const double rk = p_.radius[k];
            const Material& matk = materials_[p_.material[k]];
            const double nu = matk.poisson_ratio;
            const double pre = -gamma * (1.0 + nu) / (2.0 * M_PI * matk.youngs_modulus);
            const double k1 = 3.0 - 4.0 * nu, k2 = 1.0 - 2.0 * nu;
            inc.clear();
            // only real contacts (overlap or force) enter; the slots of the others are zeroed
            auto add = [&](const Vec3& nq, double depth, double delta, double f, double r_eff,
                           double* slot) {
                *slot = 0.0;
                if (!(delta > 0.0) && !(f > 0.0)) return;
                inc.push_back({nq, -depth * nq, f > 0.0 ? pre * f : 0.0,
                               std::sqrt(r_eff * std::max(delta, 0.0)), 0.0, slot});
            };
            for (Index q = nl_.offsets[k]; q < nl_.offsets[k + 1]; ++q) {
                const double* g = &pair_geo_[5 * q];
                const double rj = p_.radius[nl_.j[q]];
                add(Vec3(g[0], g[1], g[2]), rk - 0.5 * lens * g[3], g[3], fn_pair[q],
                    rk * rj / (rk + rj), &pair_corr_[2 * q]);
            }
            for (Index s = nl_.t_offsets[k]; s < nl_.t_offsets[k + 1]; ++s) {
                const Index q = nl_.t_pairs[s];
                const double* g = &pair_geo_[5 * q];
                const double ri = p_.radius[nl_.i[q]];
                add(Vec3(-g[0], -g[1], -g[2]), rk - 0.5 * lens * g[3], g[3], fn_pair[q],
                    rk * ri / (rk + ri), &pair_corr_[2 * q + 1]);
            }
            const Vec3 xk = row3(p_.x.data(), k);
            for (int w = 0; w < nw; ++w) {
                const std::size_t s = static_cast<std::size_t>(k) * nw + w;
                const Wall& wl = walls_[w];
                const double delta = rk - (xk - wl.point).dot(wl.normal);
                add(wl.normal, rk - lens * delta, delta, fn_wall[s], rk, &wall_corr_[s]);
            }
            const std::size_t m = inc.size();
            if (m < 2) continue;
            const double dmax = adv ? mc.mpr * rk : 0.0;
            const bool per_term = adv && mc.scope == MprScope::term;
            auto clip_term = [&](double t) {
                if (per_term && exceeds(t, dmax)) { ++my_sw; return limit(t, dmax); }
                return t;
            };
            // each unordered pair once: d, u and n_k.n_c are shared by k->c and c->k
            // (u_ck = -u_kc, so n_c.u_ck = -n_c.u_kc and n_k.u_ck = -n_k.u_kc). Target c
            // receives its terms in ascending source order (deterministic).
            for (std::size_t c = 1; c < m; ++c) {
                Incident& C = inc[c];
                for (std::size_t s = 0; s < c; ++s) {
                    Incident& S = inc[s];
                    if (S.src == 0.0 && C.src == 0.0) continue;
                    const Vec3 dv = C.cp - S.cp;
                    const double d = dv.norm();
                    if (!(d > 0.0)) {  // coincident points: the kernel's own tangent choice
                        if (S.src != 0.0)
                            C.w += clip_term(S.src / pre * boussinesq_influence(
                                S.n, C.n, S.cp, C.cp, S.a, matk.youngs_modulus, nu, gamma));
                        if (C.src != 0.0)
                            S.w += clip_term(C.src / pre * boussinesq_influence(
                                C.n, S.n, C.cp, S.cp, C.a, matk.youngs_modulus, nu, gamma));
                        continue;
                    }
                    const double inv_d = 1.0 / d;
                    const Vec3 u = dv * inv_d;
                    const double a = S.n.dot(u), b = C.n.dot(u), cc = S.n.dot(C.n);
                    // 1/max(d, a_patch): the regularised distance (patch radius of the source)
                    if (S.src != 0.0)
                        C.w += clip_term(S.src * bracket(a, b, cc, k1, k2) *
                                         (d >= S.a ? inv_d : 1.0 / S.a));
                    if (C.src != 0.0)
                        S.w += clip_term(C.src * bracket(-b, -a, cc, k1, k2) *
                                         (d >= C.a ? inv_d : 1.0 / C.a));
                }
            }
            for (std::size_t c = 0; c < m; ++c) {
                double w = inc[c].w;
                if (adv && mc.scope == MprScope::sum && !combined && exceeds(w, dmax)) {
                    w = limit(w, dmax);
                    ++my_sw;
                }
                *inc[c].slot = w;
                if (w / rk > my_mx) { my_mx = w / rk; my_k = k; }
            }
        }
        mx[parallel::thread_id()] = my_mx;
        mx_k[parallel::thread_id()] = my_k;
        switched[parallel::thread_id()] = my_sw;
    }
    if (combined && mc.scope == MprScope::sum) {
        std::int64_t sw = 0;
#pragma omp parallel for schedule(static) reduction(+ : sw) if (np >= parallel::kParallelMin)
        for (Index q = 0; q < np; ++q) {
            const double dmax = mc.mpr * std::min(p_.radius[nl_.i[q]], p_.radius[nl_.j[q]]);
            const double w = pair_corr_[2 * q] + pair_corr_[2 * q + 1];
            if (exceeds(w, dmax)) {
                ++sw;
                const double scale = mc.action == MprAction::fallback ? 0.0 : std::abs(limit(w, dmax) / w);
                pair_corr_[2 * q] *= scale;
                pair_corr_[2 * q + 1] *= scale;
            }
        }
        const std::size_t nwc = wall_corr_.size();
        for (std::size_t s = 0; s < nwc; ++s) {
            const double dmax = mc.mpr * p_.radius[s / nw];
            if (exceeds(wall_corr_[s], dmax)) { wall_corr_[s] = limit(wall_corr_[s], dmax); ++sw; }
        }
        switched[0] += sw;
    }
    double best = 0.0;
    Index best_k = -1;
    std::int64_t sw = 0;
    for (int t = 0; t < nth; ++t) {
        if (mx[t] > best || (mx[t] == best && mx_k[t] >= 0 && (best_k < 0 || mx_k[t] < best_k))) {
            best = mx[t];
            best_k = mx_k[t];
        }
        sw += switched[t];
    }
    diag_.max_mc_ratio = best;
    diag_.mc_particle = best_k;
    diag_.n_switched = sw;
    if (best > mc.runaway_ratio) {
        std::ostringstream s;
        s << "multi-contact runaway at step " << step_ << ": the correction at particle " << best_k
          << " (id " << p_.id[best_k] << ") reached " << best << " of its radius (limit "
          << mc.runaway_ratio << "); the explicit fixed point of the multi-contact law has no "
          << "solution at this compression. Use the advanced model (MultiContact(mpr=...)).";
        throw SimulationError(s.str(), step_, best_k, -1, "multicontact");
    }
}

template void Simulation::multicontact_stage<HertzLaw>(const HertzLaw&);
template void Simulation::multicontact_stage<HookeLaw>(const HookeLaw&);
template double Simulation::mc_normal_forces<HertzLaw>(const HertzLaw&, double*, double*, Index&) const;
template double Simulation::mc_normal_forces<HookeLaw>(const HookeLaw&, double*, double*, Index&) const;

}  // namespace mcdem
