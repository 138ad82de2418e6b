// The multi-contact aggregation stage (see mcdem/multicontact.hpp for the physics).
#include "mcdem/multicontact.hpp"

#include "mcdem/contact/registry.hpp"
#include "mcdem/parallel.hpp"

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
    std::vector<double> nx, ny, nz;  // inward unit normal
    std::vector<double> px, py, pz;  // contact point relative to the particle centre [m]
    std::vector<double> a, inva;     // contact patch radius (regularises d -> 0), 1/a [m, 1/m]
    std::vector<double> src;         // -gamma (1+nu) F / (2 pi E) as a source (0: no force) [m]
    std::vector<double> w;           // accumulated correction as a target [m]
    std::vector<double> tf;          // scratch: the terms of one target
    std::vector<std::int64_t> f;     // force index (pair q, or P + wall slot)
    std::vector<double*> slot;       // where this side's correction goes
    std::vector<char> pos;           // geometric overlap > 0
    void grow() {
        cap = 2 * cap + 16;
        for (auto* v : {&nx, &ny, &nz, &px, &py, &pz, &a, &inva, &src, &w, &tf}) v->resize(cap);
        f.resize(cap);
        slot.resize(cap);
        pos.resize(cap);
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
    const double* __restrict nx = R.nx.data();
    const double* __restrict ny = R.ny.data();
    const double* __restrict nz = R.nz.data();
    const double* __restrict px = R.px.data();
    const double* __restrict py = R.py.data();
    const double* __restrict pz = R.pz.data();
    const double* __restrict inva = R.inva.data();
    const double* __restrict src = R.src.data();
    double* __restrict w = R.w.data();
    if (!Store)
        for (std::size_t c = 0; c < m; ++c) w[c] = 0.0;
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

Index user_index(const McContext& ctx, Index k) { return ctx.order.empty() ? k : ctx.order[k]; }
}  // namespace

void MultiContactStage::resize(std::size_t np, std::size_t nwc) {
    if (!params_.enabled) {
        *this = MultiContactStage(params_);  // frees every array
        return;
    }
    geo_.resize(np);
    pair_corr_.resize(2 * np, 0.0);
    wall_corr_.resize(nwc, 0.0);
}

// Geometry of every pair (McPairGeometry, reused by the pair forces): per particle over its
// CSR row (x_i, v_i loaded once; the arithmetic of Simulation::pair_geometry).
void MultiContactStage::compute_geometry(const McContext& ctx) {
    const Particles& P = ctx.p;
    const Index n = P.size();
    McPairGeometry& G = geo_;
    const double* X = P.x.data();
    const double* V = P.v.data();
#pragma omp parallel for schedule(static) if (n >= parallel::kParallelMin)
    for (Index i = 0; i < n; ++i) {
        const Vec3 xi = row3(X, i), vi = row3(V, i);
        const double ri = P.radius[i];
        for (Index q = ctx.nl.offsets[i]; q < ctx.nl.offsets[i + 1]; ++q) {
            const Index j = ctx.nl.j[q];
            Vec3 d = xi - row3(X, j);
            Vec3 dv = vi - row3(V, j);
            ctx.box.minimum_image(d, dv);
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

template <class Law>
void MultiContactStage::run(const Law& law, const McContext& ctx, StageTimers& timers) {
    const Index np = ctx.nl.n_pairs();
    {
        StageClock clock(timers, Stage::mc_geometry);
        compute_geometry(ctx);
    }
    StageClock clock(timers, Stage::mc_aggregate);
    if (params_.mode == MCMode::explicit_lag) {
        aggregate(ctx, ctx.pair_fn.data(), ctx.wall_fn.data());
        return;
    }
    // implicit: Jacobi fixed point F <- f(delta + K F), started from the last step's forces
    const std::size_t nwc = ctx.wall_fn.size();
    scratch_.resize(2 * (np + nwc));
    double* f_it = scratch_.data();
    double* f_new = f_it + np + nwc;
    std::copy(ctx.pair_fn.begin(), ctx.pair_fn.end(), f_it);
    std::copy(ctx.wall_fn.begin(), ctx.wall_fn.end(), f_it + np);
    double res = 0.0;
    Index worst = -1;
    int it = 0;
    // Stalled iteration: a capped (MPR) law makes the fixed-point map piecewise, and the
    // Jacobi iterate can settle into a cycle between capped and uncapped states instead of
    // converging (seen at phi = 0.89: residual 0.04 for 190 iterations). When the residual
    // has not improved on its best for kStallIterations iterations, the relaxation is halved
    // (down to kMinRelaxation): a damped iteration of the same map, same fixed point. A pure
    // function of the iterates, so deterministic; an iteration that keeps improving never
    // triggers it and is bit-identical to the plain Jacobi iteration.
    constexpr int kStallIterations = 10;
    constexpr double kMinRelaxation = 1.0 / 64.0;
    double omega = params_.relaxation, best = std::numeric_limits<double>::infinity();
    int stall = 0;
    // the geometry is fixed within the step: the kernels are evaluated once (build) and every
    // iteration is a per-particle mat-vec (apply)
    for (; it < params_.max_iterations; ++it) {
        aggregate(ctx, f_it, f_it + np, it == 0 ? MCPass::build : MCPass::apply);
        const double fmax = normal_forces(law, ctx, f_new, f_new + np, worst);
        double dmax = 0.0;
        for (std::size_t q = 0; q < np + nwc; ++q)
            dmax = std::max(dmax, std::abs(f_new[q] - f_it[q]));
        res = fmax > 0.0 ? dmax / fmax : 0.0;
        if (res < best) {
            best = res;
            stall = 0;
        } else if (++stall >= kStallIterations && omega > kMinRelaxation) {
            omega *= 0.5;
            stall = 0;
        }
        for (std::size_t q = 0; q < np + nwc; ++q) f_it[q] += omega * (f_new[q] - f_it[q]);
        if (res <= params_.tolerance) {
            ++it;
            break;
        }
        if (!std::isfinite(res)) break;
    }
    diag_.implicit_residual = res;
    diag_.implicit_iterations = it;
    diag_.implicit_relaxation = omega;
    if (!(res <= params_.tolerance)) {
        std::ostringstream s;
        s << "implicit multi-contact fixed point did not converge at step " << ctx.step << " after "
          << it << " iterations (relative residual " << res << " > tolerance " << params_.tolerance
          << "): the multi-contact law has no equilibrium here (runaway). Largest change at pair "
          << worst;
        Index a = -1, b = -1;
        if (worst >= 0 && worst < np) {
            a = ctx.nl.i[worst];
            b = ctx.nl.j[worst];
            s << " = particles " << user_index(ctx, a) << " (id " << ctx.p.id[a] << ") and "
              << user_index(ctx, b) << " (id " << ctx.p.id[b] << ")";
        } else if (worst >= np) {
            const Index nw = static_cast<Index>(ctx.walls.size());
            a = (worst - np) / nw;
            b = -((worst - np) % nw + 1);
            s << " = particle " << user_index(ctx, a) << " (id " << ctx.p.id[a] << ") and wall "
              << (-b - 1);
        }
        if (omega < params_.relaxation) s << " (relaxation reduced to " << omega << " on stalling)";
        s << ". Use the advanced model (MultiContact(mpr=...)), a smaller load step, or "
             "relaxation < 1.";
        throw SimulationError(s.str(), ctx.step, a >= 0 ? user_index(ctx, a) : a,
                              b >= 0 ? user_index(ctx, b) : b, "multicontact");
    }
    aggregate(ctx, f_it, f_it + np, MCPass::apply);
}

template <class Law>
double MultiContactStage::normal_forces(const Law& law, const McContext& ctx, double* fn_pair,
                                        double* fn_wall, Index& worst) const {
    const Particles& P = ctx.p;
    const Index np = ctx.nl.n_pairs();
    const Index n = P.size();
    const int nw = static_cast<int>(ctx.walls.size());
    const double zeta = ctx.zeta;
    double fmax = 0.0;
#pragma omp parallel for schedule(static) reduction(max : fmax) if (np >= parallel::kParallelMin)
    for (Index q = 0; q < np; ++q) {
        const Index i = ctx.nl.i[q], j = ctx.nl.j[q];
        const double de = geo_.overlap[q] + pair_corr_[2 * q] + pair_corr_[2 * q + 1];
        double f = 0.0;
        if (de > 0.0) {
            const double ri = P.radius[i], rj = P.radius[j];
            const double r_eff = ri * rj / (ri + rj);
            const double m_eff = P.mass[i] * P.mass[j] / (P.mass[i] + P.mass[j]);
            const PairMaterial mat =
                ctx.pair_mat[P.material[i] * ctx.materials.size() + P.material[j]];
            const double s_n = law.stiffness(mat, r_eff, de);
            f = law.force(mat, r_eff, de) - zeta * std::sqrt(m_eff * s_n) * geo_.normal_velocity[q];
        }
        fn_pair[q] = f;
        fmax = std::max(fmax, std::abs(f));
    }
#pragma omp parallel for schedule(static) reduction(max : fmax) if (n >= parallel::kParallelMin)
    for (Index k = 0; k < n; ++k) {
        const Vec3 xk = row3(P.x.data(), k), vk = row3(P.v.data(), k);
        for (int w = 0; w < nw; ++w) {
            const std::size_t s = static_cast<std::size_t>(k) * nw + w;
            const Wall& wl = ctx.walls[w];
            const double de = P.radius[k] - (xk - wl.point).dot(wl.normal) + wall_corr_[s];
            double f = 0.0;
            if (de > 0.0) {
                const PairMaterial mat = ctx.wall_mat[P.material[k] * nw + w];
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
    const double* f_it = scratch_.data();
    for (Index q = 0; q < np; ++q) {
        const double d = std::abs(fn_pair[q] - f_it[q]);
        if (d > best) {
            best = d;
            worst = q;
        }
    }
    for (std::size_t s = 0; s < static_cast<std::size_t>(n) * nw; ++s) {
        const double d = std::abs(fn_wall[s] - f_it[np + s]);
        if (d > best) {
            best = d;
            worst = np + static_cast<Index>(s);
        }
    }
    return fmax;
}

void MultiContactStage::aggregate(const McContext& ctx, const double* fn_pair,
                                  const double* fn_wall, MCPass pass) {
    const Particles& P = ctx.p;
    const Index n = P.size();
    const Index np = ctx.nl.n_pairs();
    const int nw = static_cast<int>(ctx.walls.size());
    const MultiContactParams mc = params_;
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
                R.nx[c] = nx;
                R.ny[c] = ny;
                R.nz[c] = nz;
                R.px[c] = -depth * nx;
                R.py[c] = -depth * ny;
                R.pz[c] = -depth * nz;
                R.a[c] = std::sqrt(r_eff * std::max(delta, 0.0));
                R.inva[c] = 1.0 / R.a[c];  // +inf for a point contact: min(1/d, 1/a) = 1/d
            }
            R.src[c] = f > 0.0 ? pre * f : 0.0;
            R.f[c] = fi;
            R.slot[c] = slot;
            R.pos[c] = delta > 0.0;
        };
        for (Index q = ctx.nl.offsets[k]; q < ctx.nl.offsets[k + 1]; ++q) {
            const double* nq = &geo_.normal[3 * q];
            const double dq = geo_.overlap[q], rj = P.radius[ctx.nl.j[q]];
            add(nq[0], nq[1], nq[2], rk - 0.5 * lens * dq, dq, fn_pair[q], rk * rj / (rk + rj),
                &pair_corr_[2 * q], q);
        }
        for (Index s = ctx.nl.t_offsets[k]; s < ctx.nl.t_offsets[k + 1]; ++s) {
            const Index q = ctx.nl.t_pairs[s];
            const double* nq = &geo_.normal[3 * q];
            const double dq = geo_.overlap[q], ri = P.radius[ctx.nl.i[q]];
            add(-nq[0], -nq[1], -nq[2], rk - 0.5 * lens * dq, dq, fn_pair[q], rk * ri / (rk + ri),
                &pair_corr_[2 * q + 1], q);
        }
        const Vec3 xk = row3(P.x.data(), k);
        for (int w = 0; w < nw; ++w) {
            const std::size_t s = static_cast<std::size_t>(k) * nw + w;
            const Wall& wl = ctx.walls[w];
            const double delta = rk - (xk - wl.point).dot(wl.normal);
            add(wl.normal[0], wl.normal[1], wl.normal[2], rk - lens * delta, delta, fn_wall[s], rk,
                &wall_corr_[s], np + static_cast<std::int64_t>(s));
        }
    };
    // kernel K(s -> c) per unit source force, scalar (coincident points: the kernel's own
    // tangent choice; see boussinesq_influence)
    auto kernel = [&](const Row& R, std::size_t s, std::size_t c, double E, double nu) {
        return boussinesq_influence(
            Vec3(R.nx[s], R.ny[s], R.nz[s]), Vec3(R.nx[c], R.ny[c], R.nz[c]),
            Vec3(R.px[s], R.py[s], R.pz[s]), Vec3(R.px[c], R.py[c], R.pz[c]), R.a[s], E, nu, gamma);
    };
    if (pass == MCPass::build) {
        // count the real contacts per particle, then the row and matrix offsets (serial prefix
        // sums: the layout is a pure function of the state)
        row_.assign(n + 1, 0);
        kofs_.assign(n + 1, 0);
#pragma omp parallel if (n >= parallel::kParallelMin)
        {
            Row R;
#pragma omp for schedule(static)
            for (Index k = 0; k < n; ++k) {
                gather(k, 0.0, R);
                row_[k + 1] = R.m >= 2 ? static_cast<std::int64_t>(R.m) : 0;
            }
        }
        for (Index k = 0; k < n; ++k) {
            const std::int64_t m = row_[k + 1];
            kofs_[k + 1] = kofs_[k] + m * m;
            row_[k + 1] += row_[k];
        }
        inc_f_.resize(row_[n]);
        inc_slot_.resize(row_[n]);
        inc_pos_.resize(row_[n]);
        k_.resize(kofs_[n]);
    }
    // explicit mode with kernel_refresh > 1: kernel matrices kept across steps (see
    // MCKernelCache). All rows are rebuilt when the cache does not belong to this neighbour
    // list / these sizes / this gamma, or when step % K == 0 (a pure function of the step, so
    // a restarted run refreshes at the same steps); a row is rebuilt at once when its contact
    // list changed.
    const bool xcache =
        pass == MCPass::direct && mc.kernel_refresh > 1 && mc.mode == MCMode::explicit_lag;
    bool refresh_all = false;
    if (xcache) {
        MCKernelCache& C = kcache_;
        const bool match = C.valid && C.n_builds == ctx.nl.n_builds && C.n == n &&
                           C.n_pairs == np && C.n_walls == nw && C.gamma == gamma &&
                           C.contact_points == static_cast<int>(mc.contact_points);
        refresh_all = !match || ctx.step % mc.kernel_refresh == 0;
        if (!match) {
            C.f.assign(n, {});
            C.k.assign(n, {});
            C.n_builds = ctx.nl.n_builds;
            C.n = n;
            C.n_pairs = np;
            C.n_walls = nw;
            C.gamma = gamma;
            C.contact_points = static_cast<int>(mc.contact_points);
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
            const Material& matk = ctx.materials[P.material[k]];
            const double nu = matk.poisson_ratio, E = matk.youngs_modulus;
            const double pre = -gamma * (1.0 + nu) / (2.0 * M_PI * E);
            const double k1 = 3.0 - 4.0 * nu, k2 = 1.0 - 2.0 * nu;
            const double dmax = adv ? mc.mpr * rk : 0.0;
            auto clip_term = [&](double t) {
                if (per_term && exceeds(t, dmax)) {
                    ++my_sw;
                    return limit(t, dmax);
                }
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
                std::vector<std::int64_t>& cf = kcache_.f[k];
                std::vector<double>& ck = kcache_.k[k];
                if (m < 2) {
                    cf.clear();
                    ck.clear();
                    continue;
                }
                const bool same =
                    !refresh_all && cf.size() == m && std::equal(cf.begin(), cf.end(), R.f.begin());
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
                // all gathered contacts are real (targets)
                for (std::size_t c = 0; c < m; ++c) w[c] = row_dot(K + c * m, src, m, c);
                slot = R.slot.data();
            } else if (pass == MCPass::apply) {
                // cached row: w_c = sum_s K(s -> c) F_s over positive F_s (targets: real contacts)
                const std::int64_t r0 = row_[k];
                m = static_cast<std::size_t>(row_[k + 1] - r0);
                if (m < 2) continue;
                if (m > R.cap) {
                    while (R.cap < m) R.grow();
                }
                const std::int64_t* fi = &inc_f_[r0];
                double* __restrict src = R.src.data();
                for (std::size_t c = 0; c < m; ++c) {
                    const double f = force(fi[c]);
                    src[c] = f > 0.0 ? f : 0.0;
                }
                w = R.w.data();
                const double* K = &k_[kofs_[k]];
                for (std::size_t c = 0; c < m; ++c)
                    w[c] = (inc_pos_[r0 + c] || src[c] > 0.0) ? row_dot(K + c * m, src, m, c) : 0.0;
                slot = &inc_slot_[r0];
                // a contact that dropped out (no overlap, no force) keeps a zero correction
                for (std::size_t c = 0; c < m; ++c)
                    if (!(inc_pos_[r0 + c] || src[c] > 0.0)) *slot[c] = 0.0;
            } else {
                gather(k, pre, R);
                m = R.m;
                if (m < 2) continue;
                w = R.w.data();
                slot = R.slot.data();
                if (pass == MCPass::build) {
                    const std::int64_t r0 = row_[k];
                    double* K = &k_[kofs_[k]];
                    for (std::size_t c = 0; c < m; ++c) {
                        inc_f_[r0 + c] = R.f[c];
                        inc_slot_[r0 + c] = R.slot[c];
                        inc_pos_[r0 + c] = R.pos[c];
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
                    // all gathered contacts are real now
                    for (std::size_t c = 0; c < m; ++c)
                        w[c] = row_dot(K + c * m, R.src.data(), m, c);
                } else {
                    const bool ok = per_term    ? false
                                    : k2 != 0.0 ? row_kernels<true, false>(R, k1, k2, nullptr)
                                                : row_kernels<false, false>(R, k1, k2, nullptr);
                    if (!ok) {
                        // scalar path: per-term MPR switch, or coincident contact points.
                        // Target c receives its terms in ascending source order.
                        for (std::size_t c = 0; c < m; ++c) w[c] = 0.0;
                        for (std::size_t c = 1; c < m; ++c)
                            for (std::size_t s = 0; s < c; ++s) {
                                if (R.src[s] != 0.0)
                                    w[c] += clip_term(R.src[s] / pre * kernel(R, s, c, E, nu));
                                if (R.src[c] != 0.0)
                                    w[s] += clip_term(R.src[c] / pre * kernel(R, c, s, E, nu));
                            }
                    }
                }
            }
            for (std::size_t c = 0; c < m; ++c) {
                if (pass == MCPass::apply && !(inc_pos_[row_[k] + c] || R.src[c] > 0.0)) continue;
                double wc = w[c];
                if (adv && mc.scope == MprScope::sum && !combined && exceeds(wc, dmax)) {
                    wc = limit(wc, dmax);
                    ++my_sw;
                }
                *slot[c] = wc;
                if (wc / rk > my_mx) {
                    my_mx = wc / rk;
                    my_k = k;
                }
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
            const double dmax = mc.mpr * std::min(P.radius[ctx.nl.i[q]], P.radius[ctx.nl.j[q]]);
            const double w = pair_corr_[2 * q] + pair_corr_[2 * q + 1];
            if (exceeds(w, dmax)) {
                ++sw;
                const double scale =
                    mc.action == MprAction::fallback ? 0.0 : std::abs(limit(w, dmax) / w);
                pair_corr_[2 * q] *= scale;
                pair_corr_[2 * q + 1] *= scale;
            }
        }
        const std::size_t nwc = wall_corr_.size();
        for (std::size_t s = 0; s < nwc; ++s) {
            const double dmax = mc.mpr * P.radius[s / nw];
            if (exceeds(wall_corr_[s], dmax)) {
                wall_corr_[s] = limit(wall_corr_[s], dmax);
                ++sw;
            }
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
    diag_.max_ratio = best;
    diag_.particle = best_k;
    diag_.n_switched = sw;
    if (best > mc.runaway_ratio) {
        std::ostringstream s;
        s << "multi-contact runaway at step " << ctx.step << ": the correction at particle "
          << user_index(ctx, best_k) << " (id " << P.id[best_k] << ") reached " << best
          << " of its radius (limit " << mc.runaway_ratio
          << "); the explicit fixed point of the multi-contact law has no "
          << "solution at this compression. Use the advanced model (MultiContact(mpr=...)).";
        throw SimulationError(s.str(), ctx.step, user_index(ctx, best_k), -1, "multicontact");
    }
}

// one instantiation per registered normal law (called from Simulation::evaluate)
#define MCDEM_MC_STAGE(name, Law) \
    template void MultiContactStage::run<Law>(const Law&, const McContext&, StageTimers&);
MCDEM_NORMAL_LAWS(MCDEM_MC_STAGE)
#undef MCDEM_MC_STAGE

}  // namespace mcdem
