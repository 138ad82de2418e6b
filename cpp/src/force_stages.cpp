// The force stages of one evaluation (Simulation::evaluate): the multi-contact stage when it
// is on (multicontact.cpp), the pair stage over each particle's own neighbour-list row, and
// the gather that completes each particle's force with the transposed pairs, its walls and
// the background drag. Every loop writes only its own particle's or pair's slots
// (determinism rule, parallel.hpp).
#include "mcdem/contact/registry.hpp"
#include "mcdem/parallel.hpp"
#include "mcdem/simulation.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace mcdem {

namespace {
// row k of a (rows x 3) history array, or nullptr while it is empty (no friction)
double* history_row(std::vector<double>& h, std::size_t k) {
    return h.empty() ? nullptr : h.data() + 3 * k;
}
}  // namespace

void Simulation::evaluate(bool update_history) {
    const Index n = p_.size();
    if (n == 0) return;
    if (materials_.empty()) throw InputError("no material defined");
    if (nl_.needs_rebuild(box_)) rebuild_neighbors();
    diag_.max_overlap_ratio = 0.0;
    diag_.overlap_a = diag_.overlap_b = -1;
    diag_.max_omega_dt = 0.0;
    diag_.stiff_a = diag_.stiff_b = -1;
    auto run_law = [&](const auto& law) {
        using Law = std::decay_t<decltype(law)>;
        const bool fr = model_.has_friction();
        if (mc_.enabled()) {
            mc_.run(law, mc_context(), timers_);
            if (fr) {
                pair_stage<Law, true, true>(law, update_history);
                gather_stage<Law, true, true>(law, update_history);
            } else {
                pair_stage<Law, false, true>(law, update_history);
                gather_stage<Law, false, true>(law, update_history);
            }
        } else {
            if (fr) {
                pair_stage<Law, true, false>(law, update_history);
                gather_stage<Law, true, false>(law, update_history);
            } else {
                pair_stage<Law, false, false>(law, update_history);
                gather_stage<Law, false, false>(law, update_history);
            }
        }
    };
    with_normal_law(model_, run_law);
    // the stages offered S_n / m* (offer_guards); dt sqrt(.) is monotone, so the maximum is
    // the same as offering dt sqrt(S_n / m*) per contact
    diag_.max_omega_dt = dt_ * std::sqrt(diag_.max_omega_dt);
}

// One contact's guard candidates: the overlap ratio delta / r_min and the stiffness S_n / m*
// (the square of omega dt / dt, see evaluate). A candidate that cannot reach the thread's
// current maximum is not divided: fl(a / b) >= v implies a >= b v (1 - 2^-53), which the test
// a > b v (1 - 1e-9) admits, so the maxima and their pairs are those of dividing every contact.
MCDEM_ALWAYS_INLINE void Simulation::offer_guards(parallel::ArgMax& ov, parallel::ArgMax& st,
                                                  double delta, double r_min, double s_n,
                                                  double m_eff, Index a, Index b) {
    constexpr double kSlack = 1.0 - 1e-9;
    if (!(delta <= ov.value * r_min * kSlack)) ov.offer(delta / r_min, a, b);
    if (!(s_n <= st.value * m_eff * kSlack)) st.offer(s_n / m_eff, a, b);
}

// The guards' candidates of every thread, merged in thread order into the step's diagnostics
// (evaluate resets them; the pair stage adds the pairs, the gather the walls).
void Simulation::merge_guards(const std::vector<parallel::ArgMax>& ov,
                              const std::vector<parallel::ArgMax>& st) {
    parallel::ArgMax o{diag_.max_overlap_ratio, diag_.overlap_a, diag_.overlap_b};
    parallel::ArgMax s{diag_.max_omega_dt, diag_.stiff_a, diag_.stiff_b};
    for (std::size_t t = 0; t < ov.size(); ++t) {
        o.merge(ov[t]);
        s.merge(st[t]);
    }
    diag_.max_overlap_ratio = o.value;
    diag_.overlap_a = o.a;
    diag_.overlap_b = o.b;
    diag_.max_omega_dt = s.value;
    diag_.stiff_a = s.a;
    diag_.stiff_b = s.b;
}

// Pair stage: per particle i, the contacts of its own neighbour-list row. Each pair's force,
// normal force, history (and j-side torque) go to the pair arrays; i's own sums (with
// gravity) straight into its force and torque. Open pairs are zeroed (history reset).
template <class Law, bool Friction, bool MC>
void Simulation::pair_stage(const Law& law, bool update_history) {
    StageClock clock(timers_, Stage::pairs);
    const Index n = work().size();
    const int nth = parallel::max_threads();
    std::vector<parallel::ArgMax> ov(nth), st(nth);
#pragma omp parallel num_threads(nth) if (n >= parallel::kParallelMin)
    {
        parallel::ArgMax my_ov, my_st;
#pragma omp for schedule(dynamic, 64)
        for (Index i = 0; i < n; ++i)
            pair_row<Law, Friction, MC>(law, i, update_history, my_ov, my_st);
        ov[parallel::thread_id()] = my_ov;
        st[parallel::thread_id()] = my_st;
    }
    merge_guards(ov, st);
}

// Geometry of pair q = (i, j) for the pair stage: from the multi-contact stage when it ran
// (same state, same arithmetic), else the minimum image with a quick reject on |d|^2.
template <bool MC>
MCDEM_ALWAYS_INLINE Simulation::PairGeometry Simulation::pair_geometry_for(
    Index q, const Vec3& xj, const Vec3& vj, const Vec3& xi, const Vec3& vi, double rsum,
    const Box::Image& im) const {
    PairGeometry g;
    if constexpr (MC) {
        g.corr = mc_.pair_correction(q);
        g.dist = mc_.geometry().distance[q];
        g.open = !(rsum - g.dist > 0.0) && !(g.corr > 0.0);
        if (!g.open) g.dv = row3(mc_.geometry().rel_velocity.data(), q);
    } else {
        g.d = xi - xj;
        g.dv = vi - vj;
        im.apply(g.d, g.dv);
        const double dist2 = g.d.squaredNorm();
        g.open = dist2 >= rsum * rsum;  // quick reject: no geometric contact
        g.dist = g.open ? 0.0 : std::sqrt(dist2);
    }
    return g;
}

// The row of particle i. Everything the loop reads that is not per pair (box, model
// constants, the guards' running maxima, i's own state) is copied into locals first: the
// compiler must otherwise assume that each store of a pair's force could have changed them
// and reload them for every pair. The arithmetic is the same as evaluating them in place.
template <class Law, bool Friction, bool MC>
void Simulation::pair_row(const Law& law_in, Index i, bool update_history, parallel::ArgMax& ov_io,
                          parallel::ArgMax& st_io) {
    Particles& P = work();
    const Law law = law_in;
    const KernelConsts kc = kernel_consts();
    const Box::Image im = box_.image();
    parallel::ArgMax ov = ov_io, st = st_io;
    const double* __restrict x = P.x.data();
    const double* __restrict v = P.v.data();
    const double* __restrict omega = P.omega.data();
    const double* __restrict radius = P.radius.data();
    const double* __restrict mass = P.mass.data();
    const auto* __restrict material = P.material.data();
    const Index* __restrict nj = nl_.j.data();
    const PairMaterial* __restrict mat_row = pair_mat_.data() + material[i] * materials_.size();
    const double ri = radius[i], mi = mass[i];
    const Vec3 xi = row3(x, i), vi = row3(v, i), wi = row3(omega, i);
    // i's own side of its row, summed here in row order (the gather adds the rest)
    Vec3 fi = mi * gravity_;
    Vec3 ti = Vec3::Zero();
    const Index q1 = nl_.offsets[i + 1];
    for (Index q = nl_.offsets[i]; q < q1; ++q) {
        const Index j = nj[q];
        const double rj = radius[j];
        const double rsum = ri + rj;
        const PairGeometry g = pair_geometry_for<MC>(q, row3(x, j), row3(v, j), xi, vi, rsum, im);
        const double delta = rsum - g.dist;
        const double delta_law = delta + g.corr;
        if (g.open || !(delta_law > 0.0) || !(g.dist > 0.0)) {
            clear_pair<Friction>(q, update_history);  // not in contact
            if (!g.open && !(g.dist > 0.0)) ov.offer(std::numeric_limits<double>::infinity(), i, j);
            continue;
        }
        ContactState cs;
        if constexpr (MC) cs.n = row3(mc_.geometry().normal.data(), q);
        else cs.n = g.d / g.dist;
        cs.delta = delta_law;
        const double li = ri - 0.5 * delta, lj = rj - 0.5 * delta;
        cs.v_rel = g.dv;
        if constexpr (Friction) cs.v_rel -= (li * wi + lj * row3(omega, j)).cross(cs.n);
        cs.r_eff = ri * rj / rsum;
        const double mj = mass[j];
        cs.m_eff = mi * mj / (mi + mj);
        cs.mat = mat_row[material[j]];
        const ContactResult r = history_contact<Law, Friction>(
            law, kc, cs, history_row(pair_history_, q), update_history);
        row3(pair_force_.data(), q) = r.force;
        fi += r.force;
        pair_fn_[q] = r.fn;
        if constexpr (Friction) {
            const Vec3 nxf = cs.n.cross(r.force);
            ti += -li * nxf;
            row3(pair_torque_.data(), q) = -lj * nxf;
        }
        offer_guards(ov, st, delta, std::min(ri, rj), r.stiffness, cs.m_eff, i, j);
    }
    row3(P.f.data(), i) = fi;
    row3(P.torque.data(), i) = ti;
    ov_io = ov;
    st_io = st;
}

// The contact kernel on one contact with the model's constants; with friction its tangential
// spring is read from history (3 values) and written back when update_history (a step; an
// evaluation between steps leaves it).
template <class Law, bool Friction>
MCDEM_ALWAYS_INLINE ContactResult Simulation::history_contact(const Law& law,
                                                              const KernelConsts& kc,
                                                              const ContactState& cs,
                                                              double* history,
                                                              bool update_history) {
    Vec3 xi_h;
    Vec3* hist = nullptr;
    if constexpr (Friction) {
        xi_h = row3(history, 0);
        hist = &xi_h;
    }
    const ContactResult r = contact_force<Law, Friction>(
        law, cs, kc.zeta, kc.mu, kc.tangential_ratio, kc.tangential_damping, hist, kc.dt);
    if constexpr (Friction)
        if (update_history) row3(history, 0) = xi_h;
    return r;
}

// An open pair: no force, no torque, history reset.
template <bool Friction>
void Simulation::clear_pair(Index q, bool update_history) {
    pair_force_[3 * q] = pair_force_[3 * q + 1] = pair_force_[3 * q + 2] = 0.0;
    pair_fn_[q] = 0.0;
    if constexpr (Friction) {
        if (update_history)
            pair_history_[3 * q] = pair_history_[3 * q + 1] = pair_history_[3 * q + 2] = 0.0;
        pair_torque_[3 * q] = pair_torque_[3 * q + 1] = pair_torque_[3 * q + 2] = 0.0;
    }
}

// Gather stage: per particle k, what the pair stage left (gravity and k's own row), minus the
// pairs where k is the j side, plus its wall contacts and the background drag.
template <class Law, bool Friction, bool MC>
void Simulation::gather_stage(const Law& law, bool update_history) {
    StageClock clock(timers_, Stage::gather);
    Particles& P = work();
    const Index n = P.size();
    const int nth = parallel::max_threads();
    std::vector<parallel::ArgMax> ov(nth), st(nth);
#pragma omp parallel num_threads(nth) if (n >= parallel::kParallelMin)
    {
        parallel::ArgMax my_ov, my_st;
        if (parallel::thread_id() == 0) diag_.threads = parallel::team_size();
#pragma omp for schedule(static)
        for (Index k = 0; k < n; ++k) {
            Vec3 f = row3(P.f.data(), k);
            Vec3 t = row3(P.torque.data(), k);
            for (Index s = nl_.t_offsets[k]; s < nl_.t_offsets[k + 1]; ++s) {
                const Index q = nl_.t_pairs[s];
                f -= row3(pair_force_.data(), q);
                if constexpr (Friction) t += row3(pair_torque_.data(), q);
            }
            if constexpr (MC)
                if (mc_.conservative()) f += conjugate_force(k);
            wall_contacts<Law, Friction, MC>(law, k, update_history, f, t, my_ov, my_st);
            if (drag_ > 0.0) {
                Vec3 vp = row3(P.v.data(), k);  // peculiar velocity (drag must not fight shear)
                vp[0] -= box_.stream_velocity(P.x[3 * k + 1]);
                f -= (P.mass[k] * drag_) * vp;
                t -= (drag_ / P.inv_inertia[k]) * row3(P.omega.data(), k);
            }
            row3(P.f.data(), k) = f;
            row3(P.torque.data(), k) = t;
        }
        ov[parallel::thread_id()] = my_ov;
        st[parallel::thread_id()] = my_st;
    }
    merge_guards(ov, st);
}

// The wall contacts of particle k, in wall order, added to its force f and torque t; each
// contact's force, normal force and history go to the (particle, wall) rows.
template <class Law, bool Friction, bool MC>
void Simulation::wall_contacts(const Law& law, Index k, bool update_history, Vec3& f, Vec3& t,
                               parallel::ArgMax& ov, parallel::ArgMax& st) {
    Particles& P = work();
    const int nw = static_cast<int>(walls_.size());
    const double rk = P.radius[k];
    const Vec3 xk = row3(P.x.data(), k), vk = row3(P.v.data(), k);
    for (int w = 0; w < nw; ++w) {
        const std::size_t s = static_cast<std::size_t>(k) * nw + w;
        const Wall& wl = walls_[w];
        const double h = (xk - wl.point).dot(wl.normal);
        const double delta = rk - h;
        double corr = 0.0;
        if constexpr (MC) corr = mc_.wall_corr()[s];
        if (!(delta + corr > 0.0)) {
            wall_force_[3 * s] = wall_force_[3 * s + 1] = wall_force_[3 * s + 2] = 0.0;
            wall_fn_[s] = 0.0;
            if constexpr (Friction)
                if (update_history)
                    wall_history_[3 * s] = wall_history_[3 * s + 1] = wall_history_[3 * s + 2] =
                        0.0;
            continue;
        }
        ContactState cs;
        cs.n = wl.normal;
        cs.delta = delta + corr;
        cs.v_rel = vk - wl.velocity;
        if constexpr (Friction) cs.v_rel -= (h * row3(P.omega.data(), k)).cross(cs.n);
        cs.r_eff = rk;
        cs.m_eff = P.mass[k];
        cs.mat = wall_mat_[P.material[k] * nw + w];
        const ContactResult r = history_contact<Law, Friction>(
            law, kernel_consts(), cs, history_row(wall_history_, s), update_history);
        row3(wall_force_.data(), s) = r.force;
        wall_fn_[s] = r.fn;
        f += r.force;
        if constexpr (Friction) {
            t += -h * cs.n.cross(r.force);
        }
        offer_guards(ov, st, delta, rk, r.stiffness, cs.m_eff, k, -(w + 1));
    }
}

// The conservative closure's three-body force on particle k (MultiContactStage::conjugate):
// minus what its own sides put on their neighbours, plus what the other sides of its pairs
// put on it; row pairs, then transposed pairs, in list order.
Vec3 Simulation::conjugate_force(Index k) const {
    const double* cj = mc_.conjugate().data();
    Vec3 f = Vec3::Zero();
    for (Index q = nl_.offsets[k]; q < nl_.offsets[k + 1]; ++q)
        f += row3(cj, 2 * q + 1) - row3(cj, 2 * q);
    for (Index s = nl_.t_offsets[k]; s < nl_.t_offsets[k + 1]; ++s) {
        const Index q = nl_.t_pairs[s];
        f += row3(cj, 2 * q) - row3(cj, 2 * q + 1);
    }
    return f;
}

std::vector<double> Simulation::wall_forces() const {
    const int nw = static_cast<int>(walls_.size());
    std::vector<double> out(3 * nw, 0.0);
    const std::int64_t n = p_.size();
    for (int w = 0; w < nw; ++w) {
        double acc[3];
        parallel::block_sum<3>(
            n,
            [&](std::int64_t u, double* a) {  // in user order
                const std::size_t s =
                    static_cast<std::size_t>(to_internal(static_cast<Index>(u))) * nw + w;
                for (int c = 0; c < 3; ++c) a[c] -= wall_force_[3 * s + c];
            },
            acc);
        for (int c = 0; c < 3; ++c) out[3 * w + c] = acc[c];
    }
    return out;
}

}  // namespace mcdem
