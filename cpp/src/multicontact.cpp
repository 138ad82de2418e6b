// The multi-contact aggregation stage (see mcdem/multicontact.hpp for the physics).
#include "mcdem/multicontact.hpp"

#include "mcdem/contact/model.hpp"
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
    std::vector<double> al;          // sphere_patch: Hertz patch radius of the source / r_k [-]
    std::vector<double> src;         // -gamma (1+nu) F / (2 pi E) as a source (0: no force) [m]
    std::vector<double> w;           // accumulated correction as a target [m]
    std::vector<double> tf;          // scratch: the terms of one target
    std::vector<std::int64_t> f;     // the contacts (ContactNumbering)
    std::vector<double*> slot;       // where this side's correction goes
    std::vector<char> pos;           // geometric overlap > 0
    void grow() {
        cap = 2 * cap + 16;
        for (auto* v : {&nx, &ny, &nz, &px, &py, &pz, &a, &inva, &al, &src, &w, &tf})
            v->resize(cap);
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

// The sphere_patch kernel of one row (PatchKernelTable): symmetric pairs, K(s->c) = K(c->s) =
// G(theta, alpha_eff) per unit prefactor, plus each contact's own-load term S(alpha_c) on the
// diagonal. Store = false: w[c] = S(alpha_c) src[c] + sum_{s != c} G src[s]; Store = true: kmat[c*m
// + s] = G src[s], kmat[c*m + c] = S src[c] (src: the prefactor per unit force).
// Cons: the conservative closure (MultiContactParams::conservative), whose correction of target c
// is d W* / d F_c of the sphere's complementary energy W* = -pre [sum_c Phi(F_c) + sum_{s<c} F_s
// F_c G(theta_sc, alpha_eff)]: K(s->c) = G + dG/dalpha alpha_c^2 / (6 alpha_eff) (F_c
// d alpha_eff / d F_c = alpha_c^2 / (6 alpha_eff), alpha ~ F^(1/3)), with the smooth
// interpolant of G (coupling_smooth).
template <bool Store, bool Cons>
void row_kernels_sphere(Row& R, const PatchKernelTable& T, double* __restrict kmat) {
    const std::size_t m = R.m;
    const double* al = R.al.data();
    const double* src = R.src.data();
    double* w = R.w.data();
    for (std::size_t c = 0; c < m; ++c) {
        const double own = T.self_at(al[c]) * src[c];
        if constexpr (Store) kmat[c * m + c] = own;
        else w[c] = own;
    }
    for (std::size_t c = 1; c < m; ++c)
        for (std::size_t s = 0; s < c; ++s) {
            const double cs = R.nx[s] * R.nx[c] + R.ny[s] * R.ny[c] + R.nz[s] * R.nz[c];
            const double ae = std::sqrt(0.5 * (al[s] * al[s] + al[c] * al[c]));
            double k_sc, k_cs;  // source s -> target c, source c -> target s
            if constexpr (Cons) {
                double g_cos, g_a;
                const double g = T.coupling_smooth(cs, ae, g_cos, g_a);
                const double inv6a = ae > 0.0 ? g_a / (6.0 * ae) : 0.0;
                k_sc = g + inv6a * al[c] * al[c];
                k_cs = g + inv6a * al[s] * al[s];
            } else {
                k_sc = k_cs = T.coupling_at(cs, ae);
            }
            if constexpr (Store) {
                kmat[c * m + s] = k_sc * src[s];
                kmat[s * m + c] = k_cs * src[c];
            } else {
                w[c] += k_sc * src[s];
                w[s] += k_cs * src[c];
            }
        }
}

Index user_index(const McContext& ctx, Index k) { return ctx.order.empty() ? k : ctx.order[k]; }

ContactNumbering numbering(const McContext& ctx) {
    return {ctx.nl.n_pairs(), static_cast<std::int64_t>(ctx.walls.size())};
}

// The MPR switch of the advanced model (Ghods et al. 2022): a correction w that exceeds
// delta_max = MPR r_i (w > delta_max, or |w| > delta_max with MprSign::absolute) falls back to
// the pairwise law (MprAction::fallback: w -> 0) or is capped (MprAction::cap: w ->
// sign(w) delta_max). The scope says what is tested: each term delta_{k->c} as it is added
// (term), each side's sum w_i(c) (sum, per side) or both sides' sum w_i + w_j (sum, combined).
struct MprSwitch {
    bool on, per_term, per_side_sum, combined_sum;
    MprSign sign;
    MprAction action;
    double mpr;

    explicit MprSwitch(const MultiContactParams& mc)
        : on(mc.advanced()),
          per_term(on && mc.scope == MprScope::term),
          per_side_sum(on && mc.scope == MprScope::sum && mc.side == MprSide::per_side),
          combined_sum(on && mc.scope == MprScope::sum && mc.side == MprSide::combined),
          sign(mc.sign),
          action(mc.action),
          mpr(mc.mpr) {}
    bool exceeds(double w, double dmax) const {
        return sign == MprSign::absolute ? std::abs(w) > dmax : w > dmax;
    }
    double limit(double w, double dmax) const {  // value of a correction that exceeds dmax
        if (action == MprAction::fallback) return 0.0;
        return w > 0.0 ? dmax : -dmax;
    }
};

// The constants of particle k as a target: the kernel prefactor pre = -gamma (1+nu) /
// (2 pi E) [m/N * m], the Poisson coefficients k1 = 3 - 4 nu, k2 = 1 - 2 nu of the bracket, and
// the switch threshold delta_max = MPR r_k [m].
struct Target {
    double rk, E, nu, pre, k1, k2, dmax;
    const PatchKernelTable* tab;  // sphere_patch (pre = gamma / (E r_k)); null: half-space
};

// What one thread counts over its particles: the largest w / r and where, the switched
// contact sides.
struct Tally {
    double max_ratio = 0.0;
    Index particle = -1;
    std::int64_t switched = 0;
};

// The source force F of a contact (ContactNumbering).
struct Sources {
    const double* pair;
    const double* wall;
    ContactNumbering num;
    double operator()(std::int64_t f) const { return num.is_wall(f) ? wall[num.slot(f)] : pair[f]; }
    // src[c] = max(F_c, 0): only compressive contacts load the surface
    void load(const std::int64_t* f, std::size_t m, double* __restrict src) const {
        for (std::size_t c = 0; c < m; ++c) {
            const double fc = (*this)(f[c]);
            src[c] = fc > 0.0 ? fc : 0.0;
        }
    }
};

// The per-particle passes of one aggregation. Particle k writes only its own side's slots
// (pair_corr[2q] on the i side, [2q + 1] on the j side, wall_corr[k*W + w]), so the particles
// run in parallel without atomics.
struct Aggregation {
    const McContext& ctx;
    const McPairGeometry& geo;
    Sources F;
    MprSwitch sw;
    double gamma;
    double lens;       // depth of the contact point below the undeformed surface per unit overlap
    bool sphere;       // MCKernel::sphere_patch
    bool cons;         // MultiContactParams::conservative (sphere_patch only)
    bool all_targets;  // MCOnset::deformed: every neighbour-list pair and wall is a target
    double* pair_corr;
    double* wall_corr;

    // The fewest real contacts a particle needs for a correction: two (the other contacts'
    // load; the sphere_patch own-load term then comes with them), or one for the conservative
    // closure, whose own-load term is part of every contact's energy (so that a second
    // contact arriving at zero force changes nothing).
    std::size_t min_row() const { return cons ? 1 : 2; }

    Target target(Index k) const {
        const Material& mat = ctx.materials[ctx.p.material[k]];
        const double nu = mat.poisson_ratio, E = mat.youngs_modulus, rk = ctx.p.radius[k];
        return {rk,
                E,
                nu,
                sphere ? gamma / (E * rk) : -gamma * (1.0 + nu) / (2.0 * M_PI * E),
                3.0 - 4.0 * nu,
                1.0 - 2.0 * nu,
                sw.on ? sw.mpr * rk : 0.0,
                sphere ? &ctx.patch_tables[ctx.p.material[k]] : nullptr};
    }

    // The real contacts of particle k into R: geometric overlap delta > 0 or a positive
    // source force (a contact held open by the correction alone stays in); the slots of all
    // its neighbour pairs and walls are zeroed. Sources src = pre F. kgeom = false: the
    // kernel geometry (normals, points, patch radii) is not needed (a cached kernel matrix).
    void gather(Index k, double pre, Row& R, bool kgeom = true, bool zero_slots = true) const {
        const Particles& P = ctx.p;
        const double rk = P.radius[k];
        const std::size_t nm = ctx.materials.size();
        const std::size_t mk = static_cast<std::size_t>(P.material[k]);
        const Index q0 = ctx.nl.offsets[k], q1 = ctx.nl.offsets[k + 1];
        const Index s0 = ctx.nl.t_offsets[k], s1 = ctx.nl.t_offsets[k + 1];
        const int nw = static_cast<int>(ctx.walls.size());
        // room for every candidate first, so the loop below writes through raw pointers with
        // no capacity test; the per-contact values are copied into locals (a store of a
        // double could otherwise alias them)
        const std::size_t most = static_cast<std::size_t>(q1 - q0) + (s1 - s0) + nw;
        while (R.cap < most) R.grow();
        double* __restrict Rnx = R.nx.data(), * __restrict Rny = R.ny.data(), * __restrict Rnz = R.nz.data();
        double* __restrict Rpx = R.px.data(), * __restrict Rpy = R.py.data(), * __restrict Rpz = R.pz.data();
        double *__restrict Ra = R.a.data(), *__restrict Rinva = R.inva.data(),
                           *__restrict Ral = R.al.data(), *__restrict Rsrc = R.src.data();
        std::int64_t* __restrict Rf = R.f.data();
        double** __restrict Rslot = R.slot.data();
        char* __restrict Rpos = R.pos.data();
        const bool sph = sphere;
        const double half_lens = 0.5 * lens, full_lens = lens;
        const double* __restrict normal = geo.normal.data();
        const double* __restrict overlap = geo.overlap.data();
        const double* __restrict fpair = F.pair;
        const double* __restrict radius = P.radius.data();
        const auto* __restrict material = P.material.data();
        const PairMaterial* __restrict pm_row = ctx.pair_mat.data() + mk * nm;
        std::size_t m = 0;
        auto add = [&](double nx, double ny, double nz, double depth, double delta, double f,
                       double r_eff, double* slot, std::int64_t fi, const PairMaterial* pm) {
            if (zero_slots) *slot = 0.0;
            // MCOnset::deformed takes every neighbour-list pair and wall as a target: a
            // contact then starts where the deformed surfaces meet (delta + w = 0, zero
            // force) instead of at delta = 0 with the force of its correction already on (a
            // jump in force and energy at every contact that closes)
            if (!all_targets && !(delta > 0.0) && !(f > 0.0)) return;
            const std::size_t c = m++;
            if (kgeom) {
                Rnx[c] = nx;
                Rny[c] = ny;
                Rnz[c] = nz;
                Rpx[c] = -depth * nx;
                Rpy[c] = -depth * ny;
                Rpz[c] = -depth * nz;
                Ra[c] = std::sqrt(r_eff * std::max(delta, 0.0));
                Rinva[c] = 1.0 / Ra[c];  // +inf for a point contact: min(1/d, 1/a) = 1/d
                if (sph)  // Hertz contact radius of the source force (sqrt(R* delta) without;
                          // conservative: 0, alpha a function of the force alone)
                    Ral[c] = (f > 0.0 ? std::cbrt(0.75 * f * r_eff / pm->e_eff)
                              : cons  ? 0.0
                                      : Ra[c]) /
                             rk;
            }
            Rsrc[c] = f > 0.0 ? pre * f : 0.0;
            Rf[c] = fi;
            Rslot[c] = slot;
            Rpos[c] = delta > 0.0;
        };
        for (Index q = q0; q < q1; ++q) {
            const double* nq = &normal[3 * q];
            const Index j = ctx.nl.j[q];
            const double dq = overlap[q], rj = radius[j];
            add(nq[0], nq[1], nq[2], rk - half_lens * dq, dq, fpair[q], rk * rj / (rk + rj),
                &pair_corr[2 * q], F.num.pair(q), &pm_row[material[j]]);
        }
        for (Index s = s0; s < s1; ++s) {
            const Index q = ctx.nl.t_pairs[s];
            const double* nq = &normal[3 * q];
            const Index i = ctx.nl.i[q];
            const double dq = overlap[q], ri = radius[i];
            add(-nq[0], -nq[1], -nq[2], rk - half_lens * dq, dq, fpair[q], rk * ri / (rk + ri),
                &pair_corr[2 * q + 1], F.num.pair(q), &pm_row[material[i]]);
        }
        const Vec3 xk = row3(P.x.data(), k);
        for (int w = 0; w < nw; ++w) {
            const std::size_t s = static_cast<std::size_t>(k) * nw + w;
            const Wall& wl = ctx.walls[w];
            const double delta = rk - (xk - wl.point).dot(wl.normal);
            add(wl.normal[0], wl.normal[1], wl.normal[2], rk - full_lens * delta, delta, F.wall[s],
                rk, &wall_corr[s], F.num.wall_slot(s), &ctx.wall_mat[mk * nw + w]);
        }
        R.m = m;
    }

    // K(s -> c) per unit source force, one pair of contacts (scalar; coincident points take
    // the kernel's own tangent choice, see boussinesq_influence)
    double kernel(const Row& R, std::size_t s, std::size_t c, const Target& t) const {
        return boussinesq_influence(Vec3(R.nx[s], R.ny[s], R.nz[s]),
                                    Vec3(R.nx[c], R.ny[c], R.nz[c]),
                                    Vec3(R.px[s], R.py[s], R.pz[s]),
                                    Vec3(R.px[c], R.py[c], R.pz[c]), R.a[s], t.E, t.nu, gamma);
    }

    // The kernel matrix of R's contacts: K[c*m + s] = K(s -> c) per unit force, zero
    // diagonal [m/N]; the vectorised pair loop, or the scalar kernel where two contact
    // points coincide. Overwrites R.src.
    void build_kernels(Row& R, const Target& t, double* K) const {
        const std::size_t m = R.m;
        for (std::size_t c = 0; c < m; ++c) R.src[c] = t.pre;  // sources per unit force
        if (t.tab) {
            if (cons) row_kernels_sphere<true, true>(R, *t.tab, K);
            else row_kernels_sphere<true, false>(R, *t.tab, K);
            return;
        }
        const bool ok = t.k2 != 0.0 ? row_kernels<true, true>(R, t.k1, t.k2, K)
                                    : row_kernels<false, true>(R, t.k1, t.k2, K);
        if (!ok)
            for (std::size_t c = 0; c < m; ++c)
                for (std::size_t s = 0; s < m; ++s)
                    K[c * m + s] = s == c ? 0.0 : kernel(R, s, c, t);
    }

    // A term delta_{s->c} through the per-term switch (MprScope::term), else unchanged.
    double clip_term(double term, const Target& t, Tally& tally) const {
        if (sw.per_term && sw.exceeds(term, t.dmax)) {
            ++tally.switched;
            return sw.limit(term, t.dmax);
        }
        return term;
    }

    // w_c = sum_s K(s -> c) F_s for one kernel row kr = K[c, :] (diagonal: zero, or the
    // sphere_patch own-load term).
    double row_dot(const double* kr, const double* src, std::size_t m, const Target& t,
                   Tally& tally) const {
        double wc = 0.0;
        if (sw.per_term) {
            // the diagonal is the own-load term (sphere_patch) or exactly 0 (half-space: the
            // clipped term is 0 and adding it changes nothing)
            for (std::size_t s = 0; s < m; ++s)
                if (src[s] != 0.0) wc += clip_term(kr[s] * src[s], t, tally);
        } else {
#pragma omp simd reduction(+ : wc)
            for (std::size_t s = 0; s < m; ++s) wc += kr[s] * src[s];
        }
        return wc;
    }

    // R.w from the kernels evaluated on the fly (no matrix): the vectorised pair loop, or the
    // scalar path (per-term switch, or coincident contact points) in which target c receives
    // its terms in ascending source order.
    void direct_terms(Row& R, const Target& t, Tally& tally) const {
        if (t.tab) {
            sphere_terms(R, t, tally);
            return;
        }
        const bool ok = sw.per_term   ? false
                        : t.k2 != 0.0 ? row_kernels<true, false>(R, t.k1, t.k2, nullptr)
                                      : row_kernels<false, false>(R, t.k1, t.k2, nullptr);
        if (ok) return;
        const std::size_t m = R.m;
        double* w = R.w.data();
        for (std::size_t c = 0; c < m; ++c) w[c] = 0.0;
        for (std::size_t c = 1; c < m; ++c)
            for (std::size_t s = 0; s < c; ++s) {
                if (R.src[s] != 0.0)
                    w[c] += clip_term(R.src[s] / t.pre * kernel(R, s, c, t), t, tally);
                if (R.src[c] != 0.0)
                    w[s] += clip_term(R.src[c] / t.pre * kernel(R, c, s, t), t, tally);
            }
    }

    // direct_terms of the sphere_patch kernel; the per-term switch sees the own-load term and each
    // pair term (targets receive their terms in ascending source order, own load first).
    void sphere_terms(Row& R, const Target& t, Tally& tally) const {
        if (!sw.per_term) {
            if (cons) row_kernels_sphere<false, true>(R, *t.tab, nullptr);
            else row_kernels_sphere<false, false>(R, *t.tab, nullptr);
            return;
        }
        const std::size_t m = R.m;
        const PatchKernelTable& T = *t.tab;
        double* w = R.w.data();
        const double* al = R.al.data();
        for (std::size_t c = 0; c < m; ++c)
            w[c] = R.src[c] != 0.0 ? clip_term(T.self_at(al[c]) * R.src[c], t, tally) : 0.0;
        for (std::size_t c = 1; c < m; ++c)
            for (std::size_t s = 0; s < c; ++s) {
                const double cs = R.nx[s] * R.nx[c] + R.ny[s] * R.ny[c] + R.nz[s] * R.nz[c];
                const double g =
                    T.coupling_at(cs, std::sqrt(0.5 * (al[s] * al[s] + al[c] * al[c])));
                if (R.src[s] != 0.0) w[c] += clip_term(g * R.src[s], t, tally);
                if (R.src[c] != 0.0) w[s] += clip_term(g * R.src[c], t, tally);
            }
    }

    // Write w_c to each target's slot through the per-side switch; active == nullptr: every
    // target. Tracks the largest w / r.
    void store(Index k, std::size_t m, const double* w, double* const* slot, const char* active,
               const Target& t, Tally& tally) const {
        for (std::size_t c = 0; c < m; ++c) {
            if (active && !active[c]) continue;
            double wc = w[c];
            if (sw.per_side_sum && sw.exceeds(wc, t.dmax)) {
                wc = sw.limit(wc, t.dmax);
                ++tally.switched;
            }
            *slot[c] = wc;
            if (wc / t.rk > tally.max_ratio) {
                tally.max_ratio = wc / t.rk;
                tally.particle = k;
            }
        }
    }

    // The conservative closure's forces conjugate to the angles between particle k's contacts
    // and its share of the closure's energy, from the sources and the corrections this
    // evaluation left in k's slots. For each pair (s, c) of k's contacts, with the inward
    // normals n_s, n_c (n = (x_k - x_j) / r_kj) and P = pre F_s F_c dG/dcos(theta_sc):
    //   force on neighbour j_s:  P / r_ks (n_c - cos n_s),  on j_c: P / r_kc (n_s - cos n_c),
    // and minus their sum on k (a wall contact's normal does not move: only its partner's
    // neighbour gets a force). conj (2P x 3): the force on the neighbour of side (q, side),
    // written by the side's particle only. energy: U_k = sum_c [pre Phi(F_c) - F_c w_k(c)] +
    // pre sum_{s<c} F_s F_c G (U = sum_c law.energy(delta_law) + sum_k U_k is the closure's
    // elastic energy, the Legendre transform of W*).
    // with_w: the explicit mode's one pass, which also computes the corrections from the same
    // kernel values (slots zeroed by the gather, written through store); else the
    // corrections are those the fixed point left in the slots (implicit mode).
    template <bool WithW>
    double conjugate_row(Index k, const Target& t, Row& R, double* __restrict conj,
                         Tally* tally = nullptr) const {
        gather(k, t.pre, R, true, WithW);
        const std::size_t m = R.m;
        const PatchKernelTable& T = *t.tab;
        const double* al = R.al.data();
        const double* src = R.src.data();
        double* w = R.w.data();
        if constexpr (WithW)
            for (std::size_t c = 0; c < m; ++c) w[c] = T.self_at(al[c]) * src[c];
        auto side_of = [&](std::size_t c) -> std::ptrdiff_t {  // 2q + side, -1: a wall
            const std::int64_t f = R.f[c];
            if (F.num.is_wall(f)) return -1;
            return 2 * f + (R.slot[c] == pair_corr + 2 * f ? 0 : 1);
        };
        double u = 0.0;
        for (std::size_t c = 1; c < m; ++c) {
            const Vec3 nc(R.nx[c], R.ny[c], R.nz[c]);
            const std::ptrdiff_t sc = side_of(c);
            for (std::size_t s = 0; s < c; ++s) {
                if (!WithW && !(src[s] > 0.0 && src[c] > 0.0)) continue;
                if (WithW && !(src[s] > 0.0) && !(src[c] > 0.0)) continue;
                const Vec3 ns(R.nx[s], R.ny[s], R.nz[s]);
                const double cs = ns.dot(nc);
                const double ae = std::sqrt(0.5 * (al[s] * al[s] + al[c] * al[c]));
                double g_cos, g_a;
                const double g = T.coupling_smooth(cs, ae, g_cos, g_a);
                if constexpr (WithW) {  // the terms of row_kernels_sphere<., true>
                    const double inv6a = ae > 0.0 ? g_a / (6.0 * ae) : 0.0;
                    w[c] += (g + inv6a * al[c] * al[c]) * src[s];
                    w[s] += (g + inv6a * al[s] * al[s]) * src[c];
                    if (!(src[s] > 0.0 && src[c] > 0.0)) continue;
                }
                const double pff = src[s] * src[c] / t.pre;  // pre F_s F_c
                u += pff * g;
                const double pc = pff * g_cos;
                if (pc == 0.0) continue;
                const std::ptrdiff_t ss = side_of(s);
                if (ss >= 0) {
                    const Vec3 f = (pc / geo.distance[ss / 2]) * (nc - cs * ns);
                    for (int a = 0; a < 3; ++a) conj[3 * ss + a] += f[a];
                }
                if (sc >= 0) {
                    const Vec3 f = (pc / geo.distance[sc / 2]) * (ns - cs * nc);
                    for (int a = 0; a < 3; ++a) conj[3 * sc + a] += f[a];
                }
            }
        }
        if constexpr (WithW)
            if (m >= min_row()) store(k, m, w, R.slot.data(), nullptr, t, *tally);
        for (std::size_t c = 0; c < m; ++c) {
            const double fc = src[c] / t.pre;
            if (!(fc > 0.0)) continue;
            const double ac = al[c], a3 = ac * ac * ac;
            const double phi = 3.0 * fc * fc * T.self_integral(ac) / (a3 * a3);
            u += t.pre * phi - fc * (*R.slot[c]);
        }
        return u;
    }

    // Explicit mode with the kernel cache: rebuild particle k's matrix when due (refresh_all)
    // or when its contacts changed, then apply it to the current sources.
    void cached_row(Index k, const Target& t, bool refresh_all, MCKernelCache& C, Row& R,
                    Tally& tally) const {
        gather(k, t.pre, R, refresh_all);
        const std::size_t m = R.m;
        std::vector<std::int64_t>& cf = C.f[k];
        std::vector<double>& ck = C.k[k];
        if (m < 2) {
            cf.clear();
            ck.clear();
            return;
        }
        if (refresh_all || cf.size() != m || !std::equal(cf.begin(), cf.end(), R.f.begin())) {
            if (!refresh_all) gather(k, t.pre, R, true);  // contact set changed
            cf.assign(R.f.begin(), R.f.begin() + m);
            ck.resize(m * m);
            build_kernels(R, t, ck.data());
        }
        F.load(R.f.data(), m, R.src.data());
        for (std::size_t c = 0; c < m; ++c) R.w[c] = row_dot(&ck[c * m], R.src.data(), m, t, tally);
        store(k, m, R.w.data(), R.slot.data(), nullptr, t, tally);
    }

    // Implicit mode, an iteration after the first: the step's kernels on the current
    // iterate. Targets are the contacts that overlap or carry force; one that dropped out
    // keeps a zero correction.
    void apply_row(Index k, const Target& t, MCStepKernels& S, Row& R, Tally& tally) const {
        const std::int64_t r0 = S.row_offset[k];
        const std::size_t m = static_cast<std::size_t>(S.row_offset[k + 1] - r0);
        if (m < min_row()) return;
        while (R.cap < m) R.grow();
        F.load(&S.force[r0], m, R.src.data());
        char* active = R.pos.data();
        for (std::size_t c = 0; c < m; ++c)
            active[c] = all_targets || S.overlapping[r0 + c] || R.src[c] > 0.0;
        const double* K = &S.kernel[S.matrix_offset[k]];
        for (std::size_t c = 0; c < m; ++c)
            R.w[c] = active[c] ? row_dot(K + c * m, R.src.data(), m, t, tally) : 0.0;
        for (std::size_t c = 0; c < m; ++c)
            if (!active[c]) *S.slot[r0 + c] = 0.0;
        store(k, m, R.w.data(), &S.slot[r0], active, t, tally);
    }

    // The kernels evaluated at this state: explicit mode every step, implicit mode's first
    // iteration (keep != nullptr: particle k's contacts and matrix kept for the step).
    void direct_row(Index k, const Target& t, MCStepKernels* keep, Row& R, Tally& tally) const {
        gather(k, t.pre, R);
        const std::size_t m = R.m;
        if (m < min_row()) return;
        if (keep) {
            MCStepKernels& S = *keep;
            const std::int64_t r0 = S.row_offset[k];
            double* K = &S.kernel[S.matrix_offset[k]];
            for (std::size_t c = 0; c < m; ++c) {
                S.force[r0 + c] = R.f[c];
                S.slot[r0 + c] = R.slot[c];
                S.overlapping[r0 + c] = R.pos[c];
            }
            build_kernels(R, t, K);
            F.load(R.f.data(), m, R.src.data());
            for (std::size_t c = 0; c < m; ++c)
                R.w[c] = row_dot(K + c * m, R.src.data(), m, t, tally);
        } else {
            direct_terms(R, t, tally);
        }
        store(k, m, R.w.data(), R.slot.data(), nullptr, t, tally);
    }
};

Aggregation aggregation(const McContext& ctx, const McPairGeometry& geo,
                        const MultiContactParams& mc, const double* fn_pair, const double* fn_wall,
                        std::vector<double>& pair_corr, std::vector<double>& wall_corr) {
    return {ctx,
            geo,
            Sources{fn_pair, fn_wall, numbering(ctx)},
            MprSwitch(mc),
            mc.gamma,
            mc.contact_points == MCContactPoints::lens ? 1.0 : 0.0,
            mc.kernel == MCKernel::sphere_patch,
            mc.conservative,
            mc.onset == MCOnset::deformed,
            pair_corr.data(),
            wall_corr.data()};
}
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
    const double* R = P.radius.data();
    const Index* J = ctx.nl.j.data();
    const Index* off = ctx.nl.offsets.data();
    const Box::Image im = ctx.box.image();  // in registers (box.hpp)
#pragma omp parallel for schedule(static) if (n >= parallel::kParallelMin)
    for (Index i = 0; i < n; ++i) {
        const Vec3 xi = row3(X, i), vi = row3(V, i);
        const double ri = R[i];
        for (Index q = off[i]; q < off[i + 1]; ++q) {
            const Index j = J[q];
            Vec3 d = xi - row3(X, j);
            Vec3 dv = vi - row3(V, j);
            im.apply(d, dv);
            const double dist = d.norm();
            const Vec3 nn = dist > 0.0 ? Vec3(d / dist) : Vec3(Vec3::UnitZ());
            row3(G.normal.data(), q) = nn;
            G.overlap[q] = ri + R[j] - dist;
            G.normal_velocity[q] = dv.dot(nn);
            row3(G.rel_velocity.data(), q) = dv;
            G.distance[q] = dist;
        }
    }
}

template <class Law>
void MultiContactStage::run(const Law& law, const McContext& ctx, StageTimers& timers) {
    if (params_.kernel == MCKernel::sphere_patch)
        for (std::size_t k = 0; k < ctx.materials.size(); ++k)
            if (k >= ctx.patch_tables.size() || ctx.patch_tables[k].empty())
                throw InputError(
                    "multicontact: the sphere_patch kernel has no table for material " +
                    std::to_string(k) + " (Simulation.set_patch_kernel)");
    {
        StageClock clock(timers, Stage::mc_geometry);
        compute_geometry(ctx);
    }
    StageClock clock(timers, Stage::mc_aggregate);
    if (params_.mode == MCMode::explicit_lag) {
        if (params_.conservative) {  // corrections, three-body forces and energy in one pass
            conj_.assign(6 * static_cast<std::size_t>(ctx.nl.n_pairs()), 0.0);
            energy_.assign(ctx.p.size(), 0.0);
        }
        aggregate(ctx, ctx.pair_fn.data(), ctx.wall_fn.data());
        if (params_.conservative) {
            double u = 0.0;
            for (double e : energy_) u += e;  // internal order: thread-independent
            closure_energy_ = u;
        }
    } else {
        implicit_fixed_point(law, ctx);
        if (params_.conservative) {
            const double* f_it = iterate_.data();
            conjugate_pass(ctx, f_it, f_it + ctx.nl.n_pairs());
        }
    }
}

// The conservative closure's conjugate forces (conj_, per neighbour-list side) and energy
// (closure_energy_) from the sources of this evaluation; each particle writes its own sides.
void MultiContactStage::conjugate_pass(const McContext& ctx, const double* fn_pair,
                                       const double* fn_wall) {
    const Index n = ctx.p.size();
    conj_.assign(6 * static_cast<std::size_t>(ctx.nl.n_pairs()), 0.0);
    energy_.assign(n, 0.0);
    const Aggregation A = aggregation(ctx, geo_, params_, fn_pair, fn_wall, pair_corr_, wall_corr_);
#pragma omp parallel if (n >= parallel::kParallelMin)
    {
        Row R;
#pragma omp for schedule(dynamic, 64)
        for (Index k = 0; k < n; ++k)
            energy_[k] = A.conjugate_row<false>(k, A.target(k), R, conj_.data());
    }
    double u = 0.0;
    for (Index k = 0; k < n; ++k) u += energy_[k];  // internal order: thread-independent
    closure_energy_ = u;
}

// Jacobi fixed point F <- F + omega (f(delta + K F) - F), started from the last step's forces.
// The geometry is fixed within the step: the kernels are evaluated once (build) and every
// iteration is a per-particle mat-vec (apply).
// Stalled iteration: a capped (MPR) law makes the fixed-point map piecewise, and the Jacobi
// iterate can settle into a cycle between capped and uncapped states instead of converging
// (seen at phi = 0.89: residual 0.04 for 190 iterations). When the residual has not improved
// on its best for kStallIterations iterations, the relaxation is halved (down to
// kMinRelaxation): a damped iteration of the same map, same fixed point. A pure function of the
// iterates, so deterministic; an iteration that keeps improving never triggers it and is
// bit-identical to the plain Jacobi iteration.
template <class Law>
void MultiContactStage::implicit_fixed_point(const Law& law, const McContext& ctx) {
    constexpr int kStallIterations = 10;
    constexpr double kMinRelaxation = 1.0 / 64.0;
    const Index np = ctx.nl.n_pairs();
    const std::size_t nwc = ctx.wall_fn.size();
    iterate_.resize(2 * (np + nwc));
    double* f_it = iterate_.data();
    double* f_new = f_it + np + nwc;
    std::copy(ctx.pair_fn.begin(), ctx.pair_fn.end(), f_it);
    std::copy(ctx.wall_fn.begin(), ctx.wall_fn.end(), f_it + np);
    double res = 0.0, omega = params_.relaxation, best = std::numeric_limits<double>::infinity();
    Index worst = -1;
    int it = 0, stall = 0;
    const bool rebuild = params_.kernel == MCKernel::sphere_patch;
    for (; it < params_.max_iterations; ++it) {
        // sphere_patch: the kernels depend on the forces (patch radii), so they are rebuilt on
        // every iterate and the fixed point is that of the force-dependent law
        aggregate(ctx, f_it, f_it + np, it == 0 || rebuild ? MCPass::build : MCPass::apply);
        const double fmax = normal_forces(law, ctx, f_new, f_new + np, worst,
                                          params_.conservative ? 0.0 : ctx.zeta);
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
    if (!(res <= params_.tolerance)) fixed_point_failure(ctx, res, it, worst, omega);
    aggregate(ctx, f_it, f_it + np, MCPass::apply);
}

void MultiContactStage::fixed_point_failure(const McContext& ctx, double res, int it, Index worst,
                                            double omega) const {
    const ContactNumbering num = numbering(ctx);
    std::ostringstream s;
    s << "implicit multi-contact fixed point did not converge at step " << ctx.step << " after "
      << it << " iterations (relative residual " << res << " > tolerance " << params_.tolerance
      << "): the multi-contact law has no equilibrium here (runaway). Largest change at pair "
      << worst;
    Index a = -1, b = -1;
    int wall = -1;
    if (worst >= 0 && !num.is_wall(worst)) {
        a = ctx.nl.i[worst];
        b = ctx.nl.j[worst];
        s << " = particles " << user_index(ctx, a) << " (id " << ctx.p.id[a] << ") and "
          << user_index(ctx, b) << " (id " << ctx.p.id[b] << ")";
    } else if (worst >= 0) {
        a = num.particle(worst);
        wall = num.wall(worst);
        s << " = particle " << user_index(ctx, a) << " (id " << ctx.p.id[a] << ") and wall "
          << wall;
    }
    if (omega < params_.relaxation) s << " (relaxation reduced to " << omega << " on stalling)";
    s << ". Use the advanced model (MultiContact(mpr=...)), a smaller load step, or "
         "relaxation < 1.";
    throw SimulationError(s.str(), ctx.step, a >= 0 ? user_index(ctx, a) : -1,
                          b >= 0 ? user_index(ctx, b) : -1, "multicontact", wall);
}

// F = f(delta + w) - c_n v_n of every contact: the one contact kernel (contact/model.hpp)
// without friction, on the stage's own geometry.
template <class Law>
double MultiContactStage::normal_forces(const Law& law, const McContext& ctx, double* fn_pair,
                                        double* fn_wall, Index& worst, double zeta) const {
    const Particles& P = ctx.p;
    const Index np = ctx.nl.n_pairs();
    const Index n = P.size();
    const int nw = static_cast<int>(ctx.walls.size());
    double fmax = 0.0;
#pragma omp parallel for schedule(static) reduction(max : fmax) if (np >= parallel::kParallelMin)
    for (Index q = 0; q < np; ++q) {
        const Index i = ctx.nl.i[q], j = ctx.nl.j[q];
        const double de = geo_.overlap[q] + pair_corr_[2 * q] + pair_corr_[2 * q + 1];
        double f = 0.0;
        if (de > 0.0) {
            const double ri = P.radius[i], rj = P.radius[j];
            const ContactState cs{
                row3(geo_.normal.data(), q),
                de,
                row3(geo_.rel_velocity.data(), q),
                ri * rj / (ri + rj),
                P.mass[i] * P.mass[j] / (P.mass[i] + P.mass[j]),
                ctx.pair_mat[P.material[i] * ctx.materials.size() + P.material[j]]};
            f = contact_force<Law, false>(law, cs, zeta, 0.0, 0.0, 0.0, nullptr, 0.0).fn;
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
                const ContactState cs{wl.normal,   de,        vk - wl.velocity,
                                      P.radius[k], P.mass[k], ctx.wall_mat[P.material[k] * nw + w]};
                f = contact_force<Law, false>(law, cs, zeta, 0.0, 0.0, 0.0, nullptr, 0.0).fn;
            }
            fn_wall[s] = f;
            fmax = std::max(fmax, std::abs(f));
        }
    }
    // worst changer, in the iterate's numbering (ContactNumbering; diagnosis only, a serial
    // argmax is deterministic)
    const ContactNumbering num = numbering(ctx);
    worst = -1;
    double best = -1.0;
    const double* f_it = iterate_.data();
    const std::int64_t n_contacts = num.wall_slot(static_cast<std::size_t>(n) * nw);
    for (std::int64_t f = 0; f < n_contacts; ++f) {
        const double d = std::abs((num.is_wall(f) ? fn_wall[num.slot(f)] : fn_pair[f]) - f_it[f]);
        if (d > best) {
            best = d;
            worst = static_cast<Index>(f);
        }
    }
    return fmax;
}

void MultiContactStage::plan_step_cache(const McContext& ctx, const double* fn_pair,
                                        const double* fn_wall) {
    // count the real contacts per particle, then the row and matrix offsets (serial prefix
    // sums: the layout is a pure function of the state)
    const Index n = ctx.p.size();
    MCStepKernels& S = step_cache_;
    const Aggregation A = aggregation(ctx, geo_, params_, fn_pair, fn_wall, pair_corr_, wall_corr_);
    S.row_offset.assign(n + 1, 0);
    S.matrix_offset.assign(n + 1, 0);
#pragma omp parallel if (n >= parallel::kParallelMin)
    {
        Row R;
#pragma omp for schedule(static)
        for (Index k = 0; k < n; ++k) {
            A.gather(k, 0.0, R);
            S.row_offset[k + 1] = R.m >= A.min_row() ? static_cast<std::int64_t>(R.m) : 0;
        }
    }
    for (Index k = 0; k < n; ++k) {
        const std::int64_t m = S.row_offset[k + 1];
        S.matrix_offset[k + 1] = S.matrix_offset[k] + m * m;
        S.row_offset[k + 1] += S.row_offset[k];
    }
    S.force.resize(S.row_offset[n]);
    S.slot.resize(S.row_offset[n]);
    S.overlapping.resize(S.row_offset[n]);
    S.kernel.resize(S.matrix_offset[n]);
}

// Explicit mode with kernel_refresh > 1: kernel matrices kept across steps (MCKernelCache).
// All rows are rebuilt when the cache does not belong to this neighbour list / these sizes /
// this gamma, or when step % K == 0 (a pure function of the step, so a restarted run refreshes
// at the same steps); a row is rebuilt at once when its contact list changed.
bool MultiContactStage::refresh_kernel_cache(const McContext& ctx) {
    const MultiContactParams& mc = params_;
    const Index n = ctx.p.size(), np = ctx.nl.n_pairs();
    const int nw = static_cast<int>(ctx.walls.size());
    MCKernelCache& C = kcache_;
    const bool match = C.valid && C.n_builds == ctx.nl.n_builds && C.n == n && C.n_pairs == np &&
                       C.n_walls == nw && C.gamma == mc.gamma &&
                       C.contact_points == static_cast<int>(mc.contact_points);
    if (!match) {
        C.f.assign(n, {});
        C.k.assign(n, {});
        C.n_builds = ctx.nl.n_builds;
        C.n = n;
        C.n_pairs = np;
        C.n_walls = nw;
        C.gamma = mc.gamma;
        C.contact_points = static_cast<int>(mc.contact_points);
    }
    C.valid = true;
    return !match || ctx.step % mc.kernel_refresh == 0;
}

void MultiContactStage::aggregate(const McContext& ctx, const double* fn_pair,
                                  const double* fn_wall, MCPass pass) {
    const MultiContactParams& mc = params_;
    const Index n = ctx.p.size();
    if (pass == MCPass::build) plan_step_cache(ctx, fn_pair, fn_wall);
    const bool cached =
        pass == MCPass::direct && mc.kernel_refresh > 1 && mc.mode == MCMode::explicit_lag;
    const bool refresh_all = cached && refresh_kernel_cache(ctx);
    const bool one_pass =  // the explicit conservative closure (run)
        pass == MCPass::direct && mc.conservative && mc.mode == MCMode::explicit_lag;
    const Aggregation A = aggregation(ctx, geo_, mc, fn_pair, fn_wall, pair_corr_, wall_corr_);
    MCStepKernels& S = step_cache_;
    const int nth = parallel::max_threads();
    std::vector<Tally> tallies(nth);
#pragma omp parallel num_threads(nth) if (n >= parallel::kParallelMin)
    {
        Row R;
        Tally tally;
#pragma omp for schedule(dynamic, 64)
        for (Index k = 0; k < n; ++k) {
            const Target t = A.target(k);
            if (cached) A.cached_row(k, t, refresh_all, kcache_, R, tally);
            else if (one_pass) energy_[k] = A.conjugate_row<true>(k, t, R, conj_.data(), &tally);
            else if (pass == MCPass::apply) A.apply_row(k, t, S, R, tally);
            else A.direct_row(k, t, pass == MCPass::build ? &S : nullptr, R, tally);
        }
        tallies[parallel::thread_id()] = tally;
    }
    std::int64_t switched = A.sw.combined_sum ? combined_switch(ctx) : 0;
    // reduction in thread order, ties to the lowest particle: deterministic
    double best = 0.0;
    Index best_k = -1;
    for (const Tally& t : tallies) {
        if (t.max_ratio > best ||
            (t.max_ratio == best && t.particle >= 0 && (best_k < 0 || t.particle < best_k))) {
            best = t.max_ratio;
            best_k = t.particle;
        }
        switched += t.switched;
    }
    diag_.max_ratio = best;
    diag_.particle = best_k;
    diag_.n_switched = switched;
    if (best > mc.runaway_ratio) {
        std::ostringstream s;
        s << "multi-contact runaway at step " << ctx.step << ": the correction at particle "
          << user_index(ctx, best_k) << " (id " << ctx.p.id[best_k] << ") reached " << best
          << " of its radius (limit " << mc.runaway_ratio
          << "); the explicit fixed point of the multi-contact law has no "
          << "solution at this compression. Use the advanced model (MultiContact(mpr=...)).";
        throw SimulationError(s.str(), ctx.step, user_index(ctx, best_k), -1, "multicontact");
    }
}

std::int64_t MultiContactStage::combined_switch(const McContext& ctx) {
    const MprSwitch sw(params_);
    const Particles& P = ctx.p;
    const Index np = ctx.nl.n_pairs();
    const int nw = static_cast<int>(ctx.walls.size());
    std::int64_t switched = 0;
#pragma omp parallel for schedule(static) reduction(+ : switched) if (np >= parallel::kParallelMin)
    for (Index q = 0; q < np; ++q) {
        const double dmax = sw.mpr * std::min(P.radius[ctx.nl.i[q]], P.radius[ctx.nl.j[q]]);
        const double w = pair_corr_[2 * q] + pair_corr_[2 * q + 1];
        if (sw.exceeds(w, dmax)) {
            ++switched;
            const double scale =
                sw.action == MprAction::fallback ? 0.0 : std::abs(sw.limit(w, dmax) / w);
            pair_corr_[2 * q] *= scale;
            pair_corr_[2 * q + 1] *= scale;
        }
    }
    for (std::size_t s = 0; s < wall_corr_.size(); ++s) {
        const double dmax = sw.mpr * P.radius[s / nw];
        if (sw.exceeds(wall_corr_[s], dmax)) {
            wall_corr_[s] = sw.limit(wall_corr_[s], dmax);
            ++switched;
        }
    }
    return switched;
}

// one instantiation per registered normal law (called from Simulation::evaluate)
#define MCDEM_MC_STAGE(name, Law) \
    template void MultiContactStage::run<Law>(const Law&, const McContext&, StageTimers&);
MCDEM_NORMAL_LAWS(MCDEM_MC_STAGE)
#undef MCDEM_MC_STAGE

}  // namespace mcdem
