// The multi-contact aggregation stage (see mcdem/multicontact.hpp for the physics).
#include "mcdem/multicontact.hpp"

#include "mcdem/contact/registry.hpp"
#include "mcdem/parallel.hpp"
#include "mcdem/simulation.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <sstream>
#include <vector>

namespace mcdem {

namespace {
// The real contacts of one particle, seen from that particle, in SoA (per-thread scratch,
// reused): the O(m^2) kernel loop streams contiguous arrays and vectorises.
struct Row {
    std::size_t m = 0, cap = 0;
    std::vector<double> nx, ny, nz;   // inward unit normal
    std::vector<double> px, py, pz;   // contact point relative to the particle centre [m]
    std::vector<double> a, inva;      // contact patch radius (regularises d -> 0), 1/a [m, 1/m]
    std::vector<double> src;          // -gamma (1+nu) F / (2 pi E) as a source (0: no force) [m]
    std::vector<double> w;            // accumulated correction as a target [m]
    std::vector<double> tf;           // scratch: the terms of one target
    std::vector<std::int64_t> f;      // force index (pair q, or P + wall slot)
    std::vector<double*> slot;        // where this side's correction goes
    std::vector<char> pos;            // geometric overlap > 0
    void grow() {
        cap = 2 * cap + 16;
        for (auto* v : {&nx, &ny, &nz, &px, &py, &pz, &a, &inva, &src, &w, &tf}) v->resize(cap);
        f.resize(cap); slot.resize(cap); pos.resize(cap);
    }
};

// Every unordered pair (s < c) of the row once: d, u and n_s.n_c are shared by s->c and c->s
// (u_cs = -u_sc). Store = false: w[c] += src[s] K(s->c) and w[s] += src[c] K(c->s) (w zeroed
// here). Store = true: K(s->c) src[s] -> kmat[c*m + s] (kmat zero diagonal). Branch-free:
// zero-force sources multiply by 0, the patch regularisation 1/max(d, a) = min(1/d, 1/a)
// (exact: correctly rounded division is monotone). Returns false when two contact points
// coincide (d = 0): the caller then takes the scalar path for this particle.
template <bool K2, bool Store>
bool row_kernels(Row& R, double k1, double k2, double* __restrict kmat) {
    const std::size_t m = R.m;
    const double* __restrict nx = R.nx.data(); const double* __restrict ny = R.ny.data();
    const double* __restrict nz = R.nz.data(); const double* __restrict px = R.px.data();
    const double* __restrict py = R.py.data(); const double* __restrict pz = R.pz.data();
    const double* __restrict inva = R.inva.data(); const double* __restrict src = R.src.data();
    double* __restrict w = R.w.data();
    if (!Store) for (std::size_t c = 0; c < m; ++c) w[c] = 0.0;
    else kmat[0] = 0.0;
    double d2min = std::numeric_limits<double>::infinity();
    double* __restrict tfw = R.tf.data();  // terms s -> c of one target (summed in order)
    for (std::size_t c = 1; c < m; ++c) {
        const double cx = px[c], cy = py[c], cz = pz[c], ncx = nx[c], ncy = ny[c], ncz = nz[c];
        const double srcc = src[c], invac = inva[c];
        double* __restrict krow = Store ? kmat + c * m : tfw;
        double dmin = d2min;
#pragma omp simd reduction(min : dmin)
        for (std::size_t s = 0; s < c; ++s) {
            const double dx = cx - px[s], dy = cy - py[s], dz = cz - pz[s];
            const double d2 = dx * dx + dy * dy + dz * dz;
            dmin = std::min(dmin, d2);
            const double inv_d = 1.0 / std::sqrt(d2);
            const double a = (nx[s] * dx + ny[s] * dy + nz[s] * dz) * inv_d;  // n_s.u_sc
            const double b = (ncx * dx + ncy * dy + ncz * dz) * inv_d;        // n_c.u_sc
            const double cc = nx[s] * ncx + ny[s] * ncy + nz[s] * ncz;
            double bf = a * b + k1 * cc, bb = bf;
            if constexpr (K2) {
                bf -= k2 * (cc + b) / std::max(1.0 + a, kMinDenominator);
                bb -= k2 * (cc - a) / std::max(1.0 - b, kMinDenominator);
            }
            krow[s] = src[s] * bf * std::min(inv_d, inva[s]);
            const double tb = srcc * bb * std::min(inv_d, invac);
            if constexpr (Store) kmat[s * m + c] = tb;
            else w[s] += tb;
        }
        d2min = dmin;
        if constexpr (Store) {
            krow[c] = 0.0;
        } else {
            double wc = 0.0;
            for (std::size_t s = 0; s < c; ++s) wc += tfw[s];
            w[c] = wc;
        }
    }
    return d2min > 0.0;
}
}  // namespace

template <class Law>
void Simulation::multicontact_stage(const Law& law) {
    const Particles& P = work();
    const Index np = nl_.n_pairs();
    const Index n = P.size();
    // geometry of every pair (McPairGeometry, reused by pair_stage); per particle over its CSR
    // row (x_i, v_i loaded once; same arithmetic as pair_geometry)
    McPairGeometry& G = mc_geo_;
    const double* X = P.x.data();
    const double* V = P.v.data();
    {
        StageClock clock(timers_, Stage::mc_geometry);
#pragma omp parallel for schedule(static) if (n >= parallel::kParallelMin)
        for (Index i = 0; i < n; ++i) {
            const Vec3 xi = row3(X, i), vi = row3(V, i);
            const double ri = P.radius[i];
            for (Index q = nl_.offsets[i]; q < nl_.offsets[i + 1]; ++q) {
                const Index j = nl_.j[q];
                Vec3 d = xi - row3(X, j);
                Vec3 dv = vi - row3(V, j);
                box_.minimum_image(d, dv);
                const double dist = d.norm();
                const Vec3 nn = dist > 0.0 ? Vec3(d / dist) : Vec3(Vec3::UnitZ());
                row3(G.normal.data(), q) = nn;
                G.overlap[q] = ri + P.radius[j] - dist;
                G.normal_velocity[q] = dv.dot(nn);
                row3(G.rel_velocity.data(), q) = dv;
                G.distance[q] = dist;
            }
        }
    }
    StageClock clock(timers_, Stage::mc_aggregate);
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
    // the geometry is fixed within the step: the kernels are evaluated once (build) and every
    // iteration is a per-particle mat-vec (apply)
    for (; it < mc_.max_iterations; ++it) {
        mc_aggregate(f_it, f_it + np, it == 0 ? MCPass::build : MCPass::apply);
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
            s << " = particles " << to_user(a) << " (id " << P.id[a] << ") and " << to_user(b)
              << " (id " << P.id[b] << ")";
        } else if (worst >= np) {
            const Index nw = static_cast<Index>(walls_.size());
            a = (worst - np) / nw;
            b = -((worst - np) % nw + 1);
            s << " = particle " << to_user(a) << " (id " << P.id[a] << ") and wall " << (-b - 1);
        }
        s << ". Use the advanced model (MultiContact(mpr=...)), a smaller load step, or relaxation < 1.";
        throw SimulationError(s.str(), step_, a >= 0 ? to_user(a) : a, b >= 0 ? to_user(b) : b,
                              "multicontact");
    }
    mc_aggregate(f_it, f_it + np, MCPass::apply);
}

template <class Law>
double Simulation::mc_normal_forces(const Law& law, double* fn_pair, double* fn_wall,
                                    Index& worst) const {
    const Particles& P = work();
    const Index np = nl_.n_pairs();
    const Index n = P.size();
    const int nw = static_cast<int>(walls_.size());
    const double zeta = zeta_;
    double fmax = 0.0;
#pragma omp parallel for schedule(static) reduction(max : fmax) if (np >= parallel::kParallelMin)
    for (Index q = 0; q < np; ++q) {
        const Index i = nl_.i[q], j = nl_.j[q];
        const double de = mc_geo_.overlap[q] + pair_corr_[2 * q] + pair_corr_[2 * q + 1];
        double f = 0.0;
        if (de > 0.0) {
            const double ri = P.radius[i], rj = P.radius[j];
            const double r_eff = ri * rj / (ri + rj);
            const double m_eff = P.mass[i] * P.mass[j] / (P.mass[i] + P.mass[j]);
            const PairMaterial mat = pair_mat_[P.material[i] * materials_.size() + P.material[j]];
            const double s_n = law.stiffness(mat, r_eff, de);
            f = law.force(mat, r_eff, de) - zeta * std::sqrt(m_eff * s_n) * mc_geo_.normal_velocity[q];
        }
        fn_pair[q] = f;
        fmax = std::max(fmax, std::abs(f));
    }
#pragma omp parallel for schedule(static) reduction(max : fmax) if (n >= parallel::kParallelMin)
    for (Index k = 0; k < n; ++k) {
        const Vec3 xk = row3(P.x.data(), k), vk = row3(P.v.data(), k);
        for (int w = 0; w < nw; ++w) {
            const std::size_t s = static_cast<std::size_t>(k) * nw + w;
            const Wall& wl = walls_[w];
            const double de = P.radius[k] - (xk - wl.point).dot(wl.normal) + wall_corr_[s];
            double f = 0.0;
            if (de > 0.0) {
                const PairMaterial mat = wall_mat_[P.material[k] * nw + w];
                const double s_n = law.stiffness(mat, P.radius[k], de);
                f = law.force(mat, P.radius[k], de) -
                    zeta * std::sqrt(P.mass[k] * s_n) * (vk - wl.velocity).dot(wl.normal);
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

void Simulation::mc_aggregate(const double* fn_pair, const double* fn_wall, MCPass pass) {
    const Particles& P = work();
    const Index n = P.size();
    const Index np = nl_.n_pairs();
    const int nw = static_cast<int>(walls_.size());
    const MultiContactParams mc = mc_;
    const bool adv = mc.advanced();
    const bool combined = adv && mc.side == MprSide::combined;
    const bool per_term = adv && mc.scope == MprScope::term;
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
    auto force = [&](std::int64_t f) { return f < np ? fn_pair[f] : fn_wall[f - np]; };
    // gather the real contacts of particle k into R: geometric overlap delta > 0 or a
    // positive source force (a contact held open by the correction alone stays in); the
    // slots of all its neighbour pairs and walls are zeroed
    // kgeom = false: the kernel geometry (normals, points, patch radii) is not needed (cached
    // kernel matrix), only the contact list, the sources and the slots
    auto gather = [&](Index k, double pre, Row& R, bool kgeom = true) {
        const double rk = P.radius[k];
        R.m = 0;
        auto add = [&](double nx, double ny, double nz, double depth, double delta, double f,
                       double r_eff, double* slot, std::int64_t fi) {
            *slot = 0.0;
            if (!(delta > 0.0) && !(f > 0.0)) return;
            if (R.m == R.cap) R.grow();
            const std::size_t c = R.m++;
            if (kgeom) {
                R.nx[c] = nx; R.ny[c] = ny; R.nz[c] = nz;
                R.px[c] = -depth * nx; R.py[c] = -depth * ny; R.pz[c] = -depth * nz;
                R.a[c] = std::sqrt(r_eff * std::max(delta, 0.0));
                R.inva[c] = 1.0 / R.a[c];  // +inf for a point contact: min(1/d, 1/a) = 1/d
            }
            R.src[c] = f > 0.0 ? pre * f : 0.0;
            R.f[c] = fi; R.slot[c] = slot; R.pos[c] = delta > 0.0;
        };
        for (Index q = nl_.offsets[k]; q < nl_.offsets[k + 1]; ++q) {
            const double* nq = &mc_geo_.normal[3 * q];
            const double dq = mc_geo_.overlap[q], rj = P.radius[nl_.j[q]];
            add(nq[0], nq[1], nq[2], rk - 0.5 * lens * dq, dq, fn_pair[q], rk * rj / (rk + rj),
                &pair_corr_[2 * q], q);
        }
        for (Index s = nl_.t_offsets[k]; s < nl_.t_offsets[k + 1]; ++s) {
            const Index q = nl_.t_pairs[s];
            const double* nq = &mc_geo_.normal[3 * q];
            const double dq = mc_geo_.overlap[q], ri = P.radius[nl_.i[q]];
            add(-nq[0], -nq[1], -nq[2], rk - 0.5 * lens * dq, dq, fn_pair[q], rk * ri / (rk + ri),
                &pair_corr_[2 * q + 1], q);
        }
        const Vec3 xk = row3(P.x.data(), k);
        for (int w = 0; w < nw; ++w) {
            const std::size_t s = static_cast<std::size_t>(k) * nw + w;
            const Wall& wl = walls_[w];
            const double delta = rk - (xk - wl.point).dot(wl.normal);
            add(wl.normal[0], wl.normal[1], wl.normal[2], rk - lens * delta, delta, fn_wall[s], rk,
                &wall_corr_[s], np + static_cast<std::int64_t>(s));
        }
    };
    // kernel K(s -> c) per unit source force, scalar (coincident points: the kernel's own
    // tangent choice; see boussinesq_influence)
    auto kernel = [&](const Row& R, std::size_t s, std::size_t c, double E, double nu) {
        return boussinesq_influence(Vec3(R.nx[s], R.ny[s], R.nz[s]), Vec3(R.nx[c], R.ny[c], R.nz[c]),
                                    Vec3(R.px[s], R.py[s], R.pz[s]), Vec3(R.px[c], R.py[c], R.pz[c]),
                                    R.a[s], E, nu, gamma);
    };
    if (pass == MCPass::build) {
        // count the real contacts per particle, then the row and matrix offsets (serial prefix
        // sums: the layout is a pure function of the state)
        mc_row_.assign(n + 1, 0);
        mc_kofs_.assign(n + 1, 0);
#pragma omp parallel if (n >= parallel::kParallelMin)
        {
            Row R;
#pragma omp for schedule(static)
            for (Index k = 0; k < n; ++k) {
                gather(k, 0.0, R);
                mc_row_[k + 1] = R.m >= 2 ? static_cast<std::int64_t>(R.m) : 0;
            }
        }
        for (Index k = 0; k < n; ++k) {
            const std::int64_t m = mc_row_[k + 1];
            mc_kofs_[k + 1] = mc_kofs_[k] + m * m;
            mc_row_[k + 1] += mc_row_[k];
        }
        mc_inc_f_.resize(mc_row_[n]);
        mc_inc_slot_.resize(mc_row_[n]);
        mc_inc_pos_.resize(mc_row_[n]);
        mc_k_.resize(mc_kofs_[n]);
    }
    // explicit mode with kernel_refresh > 1: kernel matrices kept across steps (see
    // MCKernelCache). All rows are rebuilt when the cache does not belong to this neighbour
    // list / these sizes / this gamma, or when step % K == 0 (a pure function of the step, so
    // a restarted run refreshes at the same steps); a row is rebuilt at once when its contact
    // list changed.
    const bool xcache = pass == MCPass::direct && mc.kernel_refresh > 1 &&
                        mc.mode == MCMode::explicit_lag;
    bool refresh_all = false;
    if (xcache) {
        MCKernelCache& C = mc_kcache_;
        const bool match = C.valid && C.n_builds == nl_.n_builds && C.n == n && C.n_pairs == np &&
                           C.n_walls == nw && C.gamma == gamma &&
                           C.contact_points == static_cast<int>(mc.contact_points);
        refresh_all = !match || step_ % mc.kernel_refresh == 0;
        if (!match) {
            C.f.assign(n, {});
            C.k.assign(n, {});
            C.n_builds = nl_.n_builds; C.n = n; C.n_pairs = np; C.n_walls = nw;
            C.gamma = gamma; C.contact_points = static_cast<int>(mc.contact_points);
        }
        C.valid = true;
    }
    const int nth = parallel::max_threads();
    std::vector<double> mx(nth, 0.0);
    std::vector<Index> mx_k(nth, -1);
    std::vector<std::int64_t> switched(nth, 0);
#pragma omp parallel num_threads(nth) if (n >= parallel::kParallelMin)
    {
        Row R;
        double my_mx = 0.0;
        Index my_k = -1;
        std::int64_t my_sw = 0;
#pragma omp for schedule(dynamic, 64)
        for (Index k = 0; k < n; ++k) {
            const double rk = P.radius[k];
            const Material& matk = materials_[P.material[k]];
            const double nu = matk.poisson_ratio, E = matk.youngs_modulus;
            const double pre = -gamma * (1.0 + nu) / (2.0 * M_PI * E);
            const double k1 = 3.0 - 4.0 * nu, k2 = 1.0 - 2.0 * nu;
            const double dmax = adv ? mc.mpr * rk : 0.0;
            auto clip_term = [&](double t) {
                if (per_term && exceeds(t, dmax)) { ++my_sw; return limit(t, dmax); }
                return t;
            };
            // w_c = sum_s K(s -> c) F_s for one cached kernel row kr = K[c, :] (diagonal is 0)
            auto row_dot = [&](const double* kr, const double* src, std::size_t m, std::size_t c) {
                double wc = 0.0;
                if (per_term) {
                    for (std::size_t s = 0; s < m; ++s)
                        if (s != c && src[s] != 0.0) wc += clip_term(kr[s] * src[s]);
                } else {
#pragma omp simd reduction(+ : wc)
                    for (std::size_t s = 0; s < m; ++s) wc += kr[s] * src[s];
                }
                return wc;
            };
            std::size_t m;
            double* w;
            double** slot;
            if (xcache) {
                gather(k, pre, R, refresh_all);
                m = R.m;
                std::vector<std::int64_t>& cf = mc_kcache_.f[k];
                std::vector<double>& ck = mc_kcache_.k[k];
                if (m < 2) { cf.clear(); ck.clear(); continue; }
                const bool same = !refresh_all && cf.size() == m &&
                                  std::equal(cf.begin(), cf.end(), R.f.begin());
                if (!same) {
                    if (!refresh_all) gather(k, pre, R, true);  // contact set changed
                    cf.assign(R.f.begin(), R.f.begin() + m);
                    ck.resize(m * m);
                    for (std::size_t c = 0; c < m; ++c) R.src[c] = pre;  // per unit force
                    const bool ok = k2 != 0.0 ? row_kernels<true, true>(R, k1, k2, ck.data())
                                              : row_kernels<false, true>(R, k1, k2, ck.data());
                    if (!ok)
                        for (std::size_t c = 0; c < m; ++c)
                            for (std::size_t s = 0; s < m; ++s)
                                ck[c * m + s] = s == c ? 0.0 : kernel(R, s, c, E, nu);
                }
                double* __restrict src = R.src.data();
                for (std::size_t c = 0; c < m; ++c) {
                    const double f = force(R.f[c]);
                    src[c] = f > 0.0 ? f : 0.0;
                }
                w = R.w.data();
                const double* K = ck.data();
                for (std::size_t c = 0; c < m; ++c)
                    w[c] = row_dot(K + c * m, src, m, c);  // all gathered contacts are real (targets)
                slot = R.slot.data();
            } else if (pass == MCPass::apply) {
                // cached row: w_c = sum_s K(s -> c) F_s over positive F_s (targets: real contacts)
                const std::int64_t r0 = mc_row_[k];
                m = static_cast<std::size_t>(mc_row_[k + 1] - r0);
                if (m < 2) continue;
                if (m > R.cap) { while (R.cap < m) R.grow(); }
                const std::int64_t* fi = &mc_inc_f_[r0];
                double* __restrict src = R.src.data();
                for (std::size_t c = 0; c < m; ++c) {
                    const double f = force(fi[c]);
                    src[c] = f > 0.0 ? f : 0.0;
                }
                w = R.w.data();
                const double* K = &mc_k_[mc_kofs_[k]];
                for (std::size_t c = 0; c < m; ++c)
                    w[c] = (mc_inc_pos_[r0 + c] || src[c] > 0.0) ? row_dot(K + c * m, src, m, c) : 0.0;
                slot = &mc_inc_slot_[r0];
                // a contact that dropped out (no overlap, no force) keeps a zero correction
                for (std::size_t c = 0; c < m; ++c)
                    if (!(mc_inc_pos_[r0 + c] || src[c] > 0.0)) *slot[c] = 0.0;
            } else {
                gather(k, pre, R);
                m = R.m;
                if (m < 2) continue;
                w = R.w.data();
                slot = R.slot.data();
                if (pass == MCPass::build) {
                    const std::int64_t r0 = mc_row_[k];
                    double* K = &mc_k_[mc_kofs_[k]];
                    for (std::size_t c = 0; c < m; ++c) {
                        mc_inc_f_[r0 + c] = R.f[c];
                        mc_inc_slot_[r0 + c] = R.slot[c];
                        mc_inc_pos_[r0 + c] = R.pos[c];
                    }
                    // kernels per unit force: sources all = pre
                    for (std::size_t c = 0; c < m; ++c) R.src[c] = pre;
                    const bool ok = k2 != 0.0 ? row_kernels<true, true>(R, k1, k2, K)
                                              : row_kernels<false, true>(R, k1, k2, K);
                    if (!ok)
                        for (std::size_t c = 0; c < m; ++c)
                            for (std::size_t s = 0; s < m; ++s)
                                K[c * m + s] = s == c ? 0.0 : kernel(R, s, c, E, nu);
                    for (std::size_t c = 0; c < m; ++c) {
                        const double f = force(R.f[c]);
                        R.src[c] = f > 0.0 ? f : 0.0;
                    }
                    for (std::size_t c = 0; c < m; ++c)
                        w[c] = row_dot(K + c * m, R.src.data(), m, c);  // all gathered contacts are real now
                } else {
                    const bool ok = per_term ? false
                                  : k2 != 0.0 ? row_kernels<true, false>(R, k1, k2, nullptr)
                                              : row_kernels<false, false>(R, k1, k2, nullptr);
                    if (!ok) {
                        // scalar path: per-term MPR switch, or coincident contact points.
                        // Target c receives its terms in ascending source order.
                        for (std::size_t c = 0; c < m; ++c) w[c] = 0.0;
                        for (std::size_t c = 1; c < m; ++c)
                            for (std::size_t s = 0; s < c; ++s) {
                                if (R.src[s] != 0.0) w[c] += clip_term(R.src[s] / pre * kernel(R, s, c, E, nu));
                                if (R.src[c] != 0.0) w[s] += clip_term(R.src[c] / pre * kernel(R, c, s, E, nu));
                            }
                    }
                }
            }
            for (std::size_t c = 0; c < m; ++c) {
                if (pass == MCPass::apply && !(mc_inc_pos_[mc_row_[k] + c] || R.src[c] > 0.0)) continue;
                double wc = w[c];
                if (adv && mc.scope == MprScope::sum && !combined && exceeds(wc, dmax)) {
                    wc = limit(wc, dmax);
                    ++my_sw;
                }
                *slot[c] = wc;
                if (wc / rk > my_mx) { my_mx = wc / rk; my_k = k; }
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
            const double dmax = mc.mpr * std::min(P.radius[nl_.i[q]], P.radius[nl_.j[q]]);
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
            const double dmax = mc.mpr * P.radius[s / nw];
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
        s << "multi-contact runaway at step " << step_ << ": the correction at particle "
          << to_user(best_k) << " (id " << P.id[best_k] << ") reached " << best << " of its radius (limit "
          << mc.runaway_ratio << "); the explicit fixed point of the multi-contact law has no "
          << "solution at this compression. Use the advanced model (MultiContact(mpr=...)).";
        throw SimulationError(s.str(), step_, to_user(best_k), -1, "multicontact");
    }
}

// one instantiation per registered normal law (called from Simulation::evaluate)
#define MCDEM_MC_STAGE(name, Law) template void Simulation::multicontact_stage<Law>(const Law&);
MCDEM_NORMAL_LAWS(MCDEM_MC_STAGE)
#undef MCDEM_MC_STAGE

}  // namespace mcdem
