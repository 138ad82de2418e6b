#include "mcdem/simulation.hpp"

#include "mcdem/contact/registry.hpp"
#include "mcdem/parallel.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace mcdem {

namespace {
std::string fmt(double x) {
    std::ostringstream s;
    s.precision(6);
    s << x;
    return s.str();
}

// Deterministic argmax candidate: larger value wins, ties -> smaller index.
struct ArgMax {
    double value = 0.0;
    Index a = -1, b = -1;
    void offer(double v, Index aa, Index bb) {
        if (v > value || (v == value && aa >= 0 && (a < 0 || aa < a))) {
            value = v;
            a = aa;
            b = bb;
        }
    }
    void merge(const ArgMax& o) { offer(o.value, o.a, o.b); }
};

}  // namespace

Simulation::Simulation(const Box& box, const ContactModelParams& model,
                       const MultiContactParams& mc, double dt)
    : box_(box), model_(model), mc_(mc) {
    model_.validate();
    mc.validate();
    set_dt(dt);
    zeta_ = damping_ratio_from_restitution(model_.normal, model_.restitution);
    nl_.skin = 0.0;
}

void Simulation::set_dt(double dt) {
    if (!(dt > 0.0) || !std::isfinite(dt))
        throw InputError("dt must be finite and > 0, got " + fmt(dt));
    dt_ = dt;
}

void Simulation::set_skin(double skin) {
    if (!(skin >= 0.0) || !std::isfinite(skin))
        throw InputError("skin must be finite and >= 0, got " + fmt(skin));
    nl_.skin = skin;
    nl_.dirty = true;
}

void Simulation::set_box(const Box& b) {
    box_ = b;
    nl_.dirty = true;
    forces_valid_ = false;
}

void Simulation::set_model(const ContactModelParams& m, const MultiContactParams& mc) {
    m.validate();
    mc.validate();
    const bool hist_change = m.has_friction() != model_.has_friction();
    model_ = m;
    mc_.set_params(mc);
    zeta_ = damping_ratio_from_restitution(model_.normal, model_.restitution);
    if (hist_change) nl_.dirty = true;
    resize_pair_arrays();
    forces_valid_ = false;
}

int Simulation::add_material(const Material& m) {
    m.validate("material " + std::to_string(materials_.size()));
    materials_.push_back(m);
    refresh_tables();
    return static_cast<int>(materials_.size()) - 1;
}

void Simulation::refresh_tables() {
    const std::size_t nm = materials_.size(), nw = walls_.size();
    pair_mat_.resize(nm * nm);
    for (std::size_t a = 0; a < nm; ++a)
        for (std::size_t b = 0; b < nm; ++b)
            pair_mat_[a * nm + b] = mix(materials_[a], materials_[b]);
    wall_mat_.resize(nm * nw);
    for (std::size_t a = 0; a < nm; ++a)
        for (std::size_t w = 0; w < nw; ++w)
            wall_mat_[a * nw + w] = walls_[w].material < 0
                                        ? mix_rigid(materials_[a])
                                        : mix(materials_[a], materials_[walls_[w].material]);
}

void Simulation::add_particles(Index n, const double* x, const double* r, const double* v,
                               const double* omega, const double* density, int material,
                               const std::int64_t* ids) {
    if (material < 0 || material >= static_cast<int>(materials_.size()))
        throw InputError("add_particles: unknown material index " + std::to_string(material));
    const Index n0 = p_.size();
    for (Index k = 0; k < n; ++k) {
        if (!(r[k] > 0.0) || !std::isfinite(r[k]))
            throw InputError("particle " + std::to_string(n0 + k) +
                             ": radius must be finite and > 0, got " + fmt(r[k]));
        for (int a = 0; a < 3; ++a) {
            if (!std::isfinite(x[3 * k + a]))
                throw InputError("particle " + std::to_string(n0 + k) + ": non-finite position");
            if (v && !std::isfinite(v[3 * k + a]))
                throw InputError("particle " + std::to_string(n0 + k) + ": non-finite velocity");
            if (omega && !std::isfinite(omega[3 * k + a]))
                throw InputError("particle " + std::to_string(n0 + k) +
                                 ": non-finite angular velocity");
        }
        const double rho = density ? density[k] : materials_[material].density;
        if (!(rho > 0.0) || !std::isfinite(rho))
            throw InputError("particle " + std::to_string(n0 + k) +
                             ": density must be finite and > 0, got " + fmt(rho));
    }
    // new particles join in the user's order; the next rebuild sorts them all again
    if (sorted_) reorder(rank_);
    p_.resize(n0 + n);
    for (Index k = 0; k < n; ++k) {
        const Index q = n0 + k;
        for (int a = 0; a < 3; ++a) {
            p_.x[3 * q + a] = x[3 * k + a];
            p_.v[3 * q + a] = v ? v[3 * k + a] : 0.0;
            p_.omega[3 * q + a] = omega ? omega[3 * k + a] : 0.0;
        }
        const double rho = density ? density[k] : materials_[material].density;
        p_.radius[q] = r[k];
        p_.mass[q] = rho * (4.0 / 3.0) * M_PI * r[k] * r[k] * r[k];
        p_.inv_mass[q] = 1.0 / p_.mass[q];
        p_.inv_inertia[q] = 1.0 / (0.4 * p_.mass[q] * r[k] * r[k]);
        p_.material[q] = material;
        p_.id[q] = ids ? ids[k] : q;
        box_.wrap(&p_.x[3 * q], &p_.v[3 * q]);
    }
    // per (particle, wall) arrays grow with the particles
    resize_pair_arrays();
    nl_.dirty = true;
    forces_valid_ = false;
}

int Simulation::add_wall(const Vec3& point, const Vec3& normal, const Vec3& velocity,
                         int material) {
    const int w = static_cast<int>(walls_.size());
    const std::string who = "wall " + std::to_string(w);
    if (!point.allFinite() || !normal.allFinite() || !velocity.allFinite())
        throw InputError(who + ": non-finite point, normal or velocity");
    if (!(normal.cwiseAbs().maxCoeff() > 0.0)) throw InputError(who + ": normal must be non-zero");
    if (material >= static_cast<int>(materials_.size()))
        throw InputError(who + ": unknown material index " + std::to_string(material));
    // stableNormalized scales by the largest component first: |n|^2 of a normal like
    // (0, 0, 1e300) overflows (and of (0, 0, 1e-300) underflows), plain normalized() would
    // store a zero normal
    Wall wl{point, normal.stableNormalized(), velocity, material};
    // reject a wall that cuts deeper than a radius into any particle
    for (Index k = 0; k < p_.size(); ++k) {
        const double h = (row3(p_.x.data(), k) - wl.point).dot(wl.normal);
        if (h < 0.0)
            throw InputError(who + ": particle " + std::to_string(k) + " (id " +
                             std::to_string(p_.id[k]) + ") lies behind the wall (distance " +
                             fmt(h) + " m)");
    }
    // Remap per-(particle, wall) arrays from W to W+1 walls.
    const std::size_t n = p_.size(), nw = walls_.size();
    auto remap = [&](std::vector<double>& a, int width) {
        if (a.empty()) return;
        std::vector<double> b(n * (nw + 1) * width, 0.0);
        for (std::size_t k = 0; k < n; ++k)
            for (std::size_t q = 0; q < nw; ++q)
                for (int c = 0; c < width; ++c)
                    b[(k * (nw + 1) + q) * width + c] = a[(k * nw + q) * width + c];
        a.swap(b);
    };
    remap(wall_force_, 3);
    remap(wall_fn_, 1);
    remap(wall_history_, 3);
    remap(mc_.wall_corr(), 1);
    walls_.push_back(wl);
    refresh_tables();
    resize_pair_arrays();
    forces_valid_ = false;
    return w;
}

void Simulation::set_wall_velocity(int w, const Vec3& v) {
    if (w < 0 || w >= static_cast<int>(walls_.size()))
        throw InputError("unknown wall " + std::to_string(w));
    if (!v.allFinite()) throw InputError("wall " + std::to_string(w) + ": non-finite velocity");
    walls_[w].velocity = v;
}

void Simulation::set_wall_point(int w, const Vec3& pt) {
    if (w < 0 || w >= static_cast<int>(walls_.size()))
        throw InputError("unknown wall " + std::to_string(w));
    if (!pt.allFinite()) throw InputError("wall " + std::to_string(w) + ": non-finite point");
    walls_[w].point = pt;
    forces_valid_ = false;
}

void Simulation::set_radii(const double* r) {
    for (Index k = 0; k < p_.size(); ++k)
        if (!(r[k] > 0.0) || !std::isfinite(r[k]))
            throw InputError("particle " + std::to_string(k) + ": radius must be finite and > 0");
    for (Index k = 0; k < p_.size(); ++k) {
        const double rho = p_.mass[k] / ((4.0 / 3.0) * M_PI * std::pow(p_.radius[k], 3));
        p_.radius[k] = r[k];
        p_.mass[k] = rho * (4.0 / 3.0) * M_PI * r[k] * r[k] * r[k];
        p_.inv_mass[k] = 1.0 / p_.mass[k];
        p_.inv_inertia[k] = 1.0 / (0.4 * p_.mass[k] * r[k] * r[k]);
    }
    copy_statics();
    nl_.dirty = true;
    forces_valid_ = false;
}

void Simulation::set_masses(const double* m) {
    for (Index k = 0; k < p_.size(); ++k)
        if (!(m[k] > 0.0) || !std::isfinite(m[k]))
            throw InputError("particle " + std::to_string(k) + ": mass must be finite and > 0");
    for (Index k = 0; k < p_.size(); ++k) {
        p_.mass[k] = m[k];
        p_.inv_mass[k] = 1.0 / m[k];
        p_.inv_inertia[k] = 1.0 / (0.4 * m[k] * p_.radius[k] * p_.radius[k]);
    }
    copy_statics();
}

void Simulation::copy_statics() {
    if (!sorted_) return;
    for (Index k = 0; k < p_.size(); ++k) {
        const Index u = order_[k];
        w_.radius[k] = p_.radius[u];
        w_.mass[k] = p_.mass[u];
        w_.inv_mass[k] = p_.inv_mass[u];
        w_.inv_inertia[k] = p_.inv_inertia[u];
    }
}

void Simulation::set_background_damping(double eta) {
    if (!(eta >= 0.0) || !std::isfinite(eta))
        throw InputError("background_damping must be finite and >= 0, got " + fmt(eta));
    drag_ = eta;
}

void Simulation::mark_moved() {
    for (Index k = 0; k < p_.size(); ++k) {
        for (int a = 0; a < 3; ++a)
            if (!std::isfinite(p_.x[3 * k + a]))
                throw InputError("particle " + std::to_string(k) + ": non-finite position");
        box_.wrap(&p_.x[3 * k], &p_.v[3 * k]);
    }
    nl_.dirty = true;
    forces_valid_ = false;
}

McContext Simulation::mc_context() const {
    static const std::vector<Index> identity;  // empty: internal = user order
    return McContext{work(),     nl_,       box_,      walls_,
                     materials_, pair_mat_, wall_mat_, pair_fn_,
                     wall_fn_,   zeta_,     step_,     sorted_ ? order_ : identity};
}

std::vector<PairField> Simulation::pair_fields() {
    std::vector<PairField> f;
    if (model_.has_friction()) f.push_back({&pair_history_, 3, true});
    if (mc_.enabled()) f.push_back({&pair_fn_, 1, false});
    return f;
}

void Simulation::resize_pair_arrays() {
    const std::size_t np = nl_.n_pairs();
    const std::size_t nwc = static_cast<std::size_t>(p_.size()) * walls_.size();
    pair_force_.resize(3 * np, 0.0);
    pair_fn_.resize(np, 0.0);
    if (model_.has_friction()) {
        pair_history_.resize(3 * np, 0.0);
        pair_torque_.resize(3 * np, 0.0);
        wall_history_.resize(3 * nwc, 0.0);
    } else {
        std::vector<double>().swap(pair_history_);
        std::vector<double>().swap(pair_torque_);
        std::vector<double>().swap(wall_history_);
    }
    mc_.resize(np, nwc);
    wall_force_.resize(3 * nwc, 0.0);
    wall_fn_.resize(nwc, 0.0);
}

void Simulation::rebuild_neighbors() {
    const Index n = p_.size();
    if (n == 0) return;
    if (spatial_sort_) {
        StageClock clock(timers_, Stage::sort);
        std::vector<Index> visit(n);  // by ascending user index
        for (Index u = 0; u < n; ++u) visit[u] = sorted_ ? rank_[u] : u;
        const std::vector<Index> src = spatial_order(work(), box_, nl_.skin, visit);
        bool same = true;
        for (Index m = 0; m < n && same; ++m) same = src[m] == m;
        if (!same) reorder(src);
    } else if (sorted_) {
        reorder(rank_);  // back to the user's order
    }
    StageClock clock(timers_, Stage::neighbors);
    nl_.build(work(), box_, pair_fields());
    resize_pair_arrays();
}

Simulation::PairGeom Simulation::pair_geometry(Index q) const {
    const Particles& P = work();
    const Index i = nl_.i[q], j = nl_.j[q];
    PairGeom g;
    g.d = row3(P.x.data(), i) - row3(P.x.data(), j);
    g.dv = row3(P.v.data(), i) - row3(P.v.data(), j);
    box_.minimum_image(g.d, g.dv);
    g.dist = g.d.norm();
    g.delta = P.radius[i] + P.radius[j] - g.dist;
    g.n = g.dist > 0.0 ? Vec3(g.d / g.dist) : Vec3(Vec3::UnitZ());
    return g;
}

// ---- the step --------------------------------------------------------------------------

// First half of velocity Verlet fused into one pass per particle (one OpenMP region instead
// of three): kick, drift, wrap, the neighbour list's displacement bookkeeping, and the count
// of particles outside the box on an open axis (outside_open_extent) with the first of them.
Simulation::LostCount Simulation::kick_drift() {
    Particles& P = work();
    const Index n = P.size();
    const double half_dt = 0.5 * dt_, dt = dt_;
    box_.advance(dt_);
    const Box& box = box_;
    const bool open = !(box.periodic[0] && box.periodic[1] && box.periodic[2]);
    double d2 = 0.0;
    Index first_lost = n, n_lost = 0;
#pragma omp parallel for schedule(static) reduction(max : d2) reduction(min : first_lost) \
    reduction(+ : n_lost) if (n >= parallel::kParallelMin)
    for (Index k = 0; k < n; ++k) {
        const double a = half_dt * P.inv_mass[k], b = half_dt * P.inv_inertia[k];
        for (int c = 0; c < 3; ++c) {
            P.v[3 * k + c] += a * P.f[3 * k + c];
            P.omega[3 * k + c] += b * P.torque[3 * k + c];
        }
        for (int c = 0; c < 3; ++c) P.x[3 * k + c] += dt * P.v[3 * k + c];
        box.wrap(&P.x[3 * k], &P.v[3 * k]);
        d2 = std::max(d2, nl_.accumulate_one(P, box, dt, k));
        if (open && outside_open_extent(P, k)) {
            ++n_lost;
            first_lost = std::min(first_lost, k);
        }
    }
    nl_.max_disp2 = std::max(nl_.max_disp2, d2);
    nl_.time_since_build += dt;
    for (Wall& w : walls_) w.point += dt_ * w.velocity;
    return {n_lost, first_lost};
}

// A particle is outside the box when, on an open axis, its centre lies farther than its own
// radius past a face (it can then touch nothing inside). NaN compares false: not "lost".
bool Simulation::outside_open_extent(const Particles& P, Index k) const {
    const double r = P.radius[k];
    bool out = false;
    for (int a = 0; a < 3; ++a)
        if (!box_.periodic[a])
            out = out || P.x[3 * k + a] < box_.lower[a] - r || P.x[3 * k + a] > box_.upper[a] + r;
    return out;
}

// Second half kick fused with the non-finite guard; returns the first bad particle or n.
Index Simulation::kick_check() {
    Particles& P = work();
    const Index n = P.size();
    const double half_dt = 0.5 * dt_;
    Index bad = n;
#pragma omp parallel for schedule(static) reduction(min : bad) if (n >= parallel::kParallelMin)
    for (Index k = 0; k < n; ++k) {
        const double a = half_dt * P.inv_mass[k], b = half_dt * P.inv_inertia[k];
        bool ok = true;
        for (int c = 0; c < 3; ++c) {
            P.v[3 * k + c] += a * P.f[3 * k + c];
            P.omega[3 * k + c] += b * P.torque[3 * k + c];
            ok = ok && std::isfinite(P.x[3 * k + c]) && std::isfinite(P.v[3 * k + c]) &&
                 std::isfinite(P.omega[3 * k + c]);
        }
        if (!ok) bad = std::min(bad, k);
    }
    return bad;
}

void Simulation::step() {
    if (!forces_valid_) {
        evaluate(false);
        forces_valid_ = true;
    }
    LostCount lost;
    {
        StageClock clock(timers_, Stage::kick_drift);
        lost = kick_drift();
    }
    time_ += dt_;
    ++step_;
    // before the forces: a removed particle takes no part in this step's evaluation, so the
    // others step exactly as if it had never been there
    if (lost.n > 0) handle_lost(lost);
    evaluate(true);
    Index bad;
    {
        StageClock clock(timers_, Stage::kick);
        bad = kick_check();
    }
    check_guards(bad);
}

void Simulation::run(std::int64_t n_steps) {
    if (n_steps < 0) throw InputError("run: n_steps must be >= 0");
    pull();
    try {
        for (std::int64_t s = 0; s < n_steps; ++s) step();
    } catch (...) {
        push();  // the user sees the state at the failure
        throw;
    }
    push();
}

void Simulation::evaluate_forces() {
    pull();
    try {
        evaluate(false);
    } catch (...) {
        push();
        throw;
    }
    forces_valid_ = true;
    push();
}

// ---- internal order ---------------------------------------------------------------------

void Simulation::set_spatial_sort(bool on) {
    spatial_sort_ = on;
    nl_.dirty = true;  // the next rebuild sorts (or restores the user order)
}

Diagnostics Simulation::diagnostics() const {
    Diagnostics d = diag_;
    auto user = [&](Index k) { return k >= 0 ? to_user(k) : k; };
    d.overlap_a = user(d.overlap_a);
    d.overlap_b = user(d.overlap_b);
    d.stiff_a = user(d.stiff_a);
    d.stiff_b = user(d.stiff_b);
    const McDiagnostics& m = mc_.diagnostics();
    d.max_mc_ratio = m.max_ratio;
    d.mc_particle = user(m.particle);
    d.n_switched = m.n_switched;
    d.implicit_residual = m.implicit_residual;
    d.implicit_iterations = m.implicit_iterations;
    d.implicit_relaxation = m.implicit_relaxation;
    return d;
}

void Simulation::pull() {
    if (!sorted_) return;
    StageClock clock(timers_, Stage::sync);
    const Index n = p_.size();
#pragma omp parallel for schedule(static) if (n >= parallel::kParallelMin)
    for (Index k = 0; k < n; ++k) {
        const Index u = order_[k];
        for (int c = 0; c < 3; ++c) {
            w_.x[3 * k + c] = p_.x[3 * u + c];
            w_.v[3 * k + c] = p_.v[3 * u + c];
            w_.omega[3 * k + c] = p_.omega[3 * u + c];
        }
    }
}

void Simulation::push() {
    if (!sorted_) return;
    StageClock clock(timers_, Stage::sync);
    const Index n = p_.size();
#pragma omp parallel for schedule(static) if (n >= parallel::kParallelMin)
    for (Index u = 0; u < n; ++u) {
        const Index k = rank_[u];
        for (int c = 0; c < 3; ++c) {
            p_.x[3 * u + c] = w_.x[3 * k + c];
            p_.v[3 * u + c] = w_.v[3 * k + c];
            p_.omega[3 * u + c] = w_.omega[3 * k + c];
            p_.f[3 * u + c] = w_.f[3 * k + c];
            p_.torque[3 * u + c] = w_.torque[3 * k + c];
        }
    }
}

namespace {
// to[m] = from[src[m]] for every field of the particles
void gather_particles(const Particles& from, const std::vector<Index>& src, Particles& to) {
    const Index n = static_cast<Index>(src.size());
    to.resize(n);
#pragma omp parallel for schedule(static) if (n >= parallel::kParallelMin)
    for (Index m = 0; m < n; ++m) {
        const Index k = src[m];
        for (int c = 0; c < 3; ++c) {
            to.x[3 * m + c] = from.x[3 * k + c];
            to.v[3 * m + c] = from.v[3 * k + c];
            to.omega[3 * m + c] = from.omega[3 * k + c];
            to.f[3 * m + c] = from.f[3 * k + c];
            to.torque[3 * m + c] = from.torque[3 * k + c];
        }
        to.radius[m] = from.radius[k];
        to.mass[m] = from.mass[k];
        to.inv_mass[m] = from.inv_mass[k];
        to.inv_inertia[m] = from.inv_inertia[k];
        to.material[m] = from.material[k];
        to.id[m] = from.id[k];
    }
}

// rows of a (N x width) array: b[m] = a[src[m]]
void gather_rows(std::vector<double>& a, const std::vector<Index>& src, std::size_t width) {
    if (a.empty()) return;
    std::vector<double> b(a.size());
    for (std::size_t m = 0; m < src.size(); ++m)
        for (std::size_t c = 0; c < width; ++c) b[m * width + c] = a[src[m] * width + c];
    a.swap(b);
}
}  // namespace

void Simulation::adopt_order(const std::vector<Index>& order) {
    const Index n = p_.size();
    bool identity = true;
    for (Index k = 0; k < static_cast<Index>(order.size()) && identity; ++k)
        identity = order[k] == k;
    sorted_ = false;
    if (identity) {
        w_ = Particles{};
        std::vector<Index>().swap(order_);
        std::vector<Index>().swap(rank_);
        return;
    }
    gather_particles(p_, order, w_);
    order_ = order;
    rank_.resize(n);
    for (Index k = 0; k < n; ++k) rank_[order_[k]] = k;
    sorted_ = true;
}

void Simulation::reorder(const std::vector<Index>& src) {
    const Index n = p_.size();
    std::vector<Index> new_index(n), new_order(n);
    bool identity = true;
    for (Index m = 0; m < n; ++m) {
        new_index[src[m]] = m;
        new_order[m] = to_user(src[m]);
        identity = identity && new_order[m] == m;
    }
    if (identity) {
        if (sorted_) gather_particles(w_, src, p_);  // back to the user's order: p_ is the state
        w_ = Particles{};
        std::vector<Index>().swap(order_);
        std::vector<Index>().swap(rank_);
        sorted_ = false;
    } else {
        Particles next;
        gather_particles(work(), src, next);
        w_ = std::move(next);
        order_ = std::move(new_order);
        rank_.resize(n);
        for (Index m = 0; m < n; ++m) rank_[order_[m]] = m;
        sorted_ = true;
    }
    permute_wall_rows(src);  // per (particle, wall) rows follow their particle
    // pairs: persistent fields carried to the new numbering; the per-evaluation results
    // are recomputed by the next evaluation (forces_valid_ is false after a reorder outside
    // a step, and a reorder inside a step precedes the force stages)
    nl_.renumber(new_index, pair_fields());
    resize_pair_arrays();
    ++n_reorders_;
}

void Simulation::permute_wall_rows(const std::vector<Index>& src) {
    const std::size_t nw = walls_.size(), n = src.size();
    if (nw == 0) return;
    std::vector<Index> slot_src(n * nw);
    for (std::size_t m = 0; m < n; ++m)
        for (std::size_t w = 0; w < nw; ++w)
            slot_src[m * nw + w] = static_cast<Index>(src[m] * nw + w);
    gather_rows(wall_force_, slot_src, 3);
    gather_rows(wall_fn_, slot_src, 1);
    gather_rows(wall_history_, slot_src, 3);
    gather_rows(mc_.wall_corr(), slot_src, 1);
}

void Simulation::remove_particles(const std::vector<Index>& user_indices) {
    const Index n = p_.size();
    std::vector<char> gone(n, 0);
    for (const Index u : user_indices) {
        if (u < 0 || u >= n)
            throw InputError("remove_particles: particle index " + std::to_string(u) +
                             " out of range [0, " + std::to_string(n) + ")");
        gone[u] = 1;
    }
    // back to the user's order: p_ then holds every field, and the neighbour list, the pair
    // fields and the per-(particle, wall) rows are numbered by user index
    if (sorted_) reorder(rank_);
    // survivors first (in their order), the removed after them: one permutation, carried by
    // the list renumbering like a spatial re-sort, then the removed tail is dropped
    std::vector<Index> src, new_index(n);
    src.reserve(n);
    for (Index u = 0; u < n; ++u)
        if (!gone[u]) {
            new_index[u] = static_cast<Index>(src.size());
            src.push_back(u);
        }
    const Index n_keep = static_cast<Index>(src.size());
    if (n_keep == n) return;
    for (Index u = 0; u < n; ++u)
        if (gone[u]) {
            new_index[u] = static_cast<Index>(src.size());
            src.push_back(u);
            lost_ids_.push_back(p_.id[u]);
            lost_steps_.push_back(step_);
        }
    permute_wall_rows(src);
    nl_.renumber(new_index, pair_fields());
    src.resize(n_keep);
    Particles next;
    gather_particles(p_, src, next);
    p_ = std::move(next);
    // a list over the survivors only (history carried by key: pairs with a removed particle
    // now have an index >= n_keep and find no partner); the next evaluation re-sorts
    nl_.build(p_, box_, pair_fields());
    nl_.dirty = true;
    resize_pair_arrays();
    forces_valid_ = false;
}

void Simulation::handle_lost(const LostCount& count) {
    const Particles& P = work();
    const Index n = P.size();
    auto who = [&](Index k) {
        return "particle " + std::to_string(to_user(k)) + " (id " + std::to_string(P.id[k]) + ")";
    };
    std::vector<Index> lost;  // user indices, ascending
    for (Index k = count.first; k < n; ++k)
        if (outside_open_extent(P, k)) lost.push_back(to_user(k));
    std::sort(lost.begin(), lost.end());
    if (lost_policy_ == LostPolicy::remove) {
        push();  // the user-order state is the one remove_particles edits
        remove_particles(lost);
        forces_valid_ = true;  // the step's own evaluation follows at once
        return;
    }
    static const char* face[2] = {"lower", "upper"};
    static const char* axis = "xyz";
    const Index k0 = to_internal(lost.front());
    std::string where;
    for (int a = 0; a < 3 && where.empty(); ++a) {
        if (box_.periodic[a]) continue;
        const double x = P.x[3 * k0 + a], r = P.radius[k0];
        const int side = x > box_.upper[a] + r ? 1 : (x < box_.lower[a] - r ? 0 : -1);
        if (side >= 0)
            where = std::string(1, axis[a]) + " = " + fmt(x) + " m, past the " + face[side] + " " +
                    axis[a] + " face " + fmt(side ? box_.upper[a] : box_.lower[a]) + " m";
    }
    std::string more;
    if (lost.size() > 1) {
        more = " and " + std::to_string(lost.size() - 1) + " more (particles";
        for (std::size_t m = 1; m < std::min<std::size_t>(lost.size(), 9); ++m)
            more += " " + std::to_string(lost[m]);
        more += lost.size() > 9 ? " ...)" : ")";
    }
    throw SimulationError("lost particles: " + who(k0) + " left the box at " + where + more +
                              " at step " + std::to_string(step_) +
                              "; add walls, make the axis periodic, enlarge the box, or "
                              "let the run remove them (Simulation(lost=\"remove\"))",
                          step_, lost.front(), lost.size() > 1 ? lost[1] : -1, "lost");
}

void Simulation::check_guards(Index bad) {
    // non-finite state: first offending particle (deterministic: smallest internal index);
    // messages and the exception name user indices and ids
    const Particles& P = work();
    const Index n = P.size();
    auto who = [&](Index k) {
        return "particle " + std::to_string(to_user(k)) + " (id " + std::to_string(P.id[k]) + ")";
    };
    if (bad < n)
        throw SimulationError("non-finite position/velocity of " + who(bad) + " at step " +
                                  std::to_string(step_) + "; reduce dt or check the input",
                              step_, to_user(bad), -1, "nan");
    if (diag_.max_overlap_ratio > max_overlap_ratio_) {
        const Index a = diag_.overlap_a, b = diag_.overlap_b;
        const std::string other = b >= 0 ? who(b) : "wall " + std::to_string(-b - 1);
        throw SimulationError("overlap/radius " + fmt(diag_.max_overlap_ratio) +
                                  " exceeds the guard " + fmt(max_overlap_ratio_) + " between " +
                                  who(a) + " and " + other + " at step " + std::to_string(step_),
                              step_, to_user(a), b >= 0 ? to_user(b) : b, "overlap");
    }
}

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
}

template <class Law, bool Friction, bool MC>
void Simulation::pair_stage(const Law& law, bool update_history) {
    StageClock clock(timers_, Stage::pairs);
    Particles& P = work();
    const Index n = P.size();
    const double zeta = zeta_, mu = model_.friction, ktr = model_.kt_ratio,
                 tdamp = model_.tangential_damping, dt = dt_;
    const double* X = P.x.data();
    const double* V = P.v.data();
    const double* W = P.omega.data();
    const int nth = parallel::max_threads();
    std::vector<ArgMax> ov(nth), st(nth);
#pragma omp parallel num_threads(nth) if (n >= parallel::kParallelMin)
    {
        ArgMax my_ov, my_st;
#pragma omp for schedule(dynamic, 64)
        for (Index i = 0; i < n; ++i) {
            const double ri = P.radius[i], mi = P.mass[i];
            const Vec3 xi = row3(X, i), vi = row3(V, i), wi = row3(W, i);
            // i's own side of its row, summed here in row order (the gather adds the rest)
            Vec3 fi = mi * gravity_;
            Vec3 ti = Vec3::Zero();
            for (Index q = nl_.offsets[i]; q < nl_.offsets[i + 1]; ++q) {
                const Index j = nl_.j[q];
                const double rj = P.radius[j];
                const double rsum = ri + rj;
                Vec3 d, dv;
                double dist;
                double corr = 0.0;
                bool open;
                if constexpr (MC) {
                    // the multi-contact stage computed this geometry already (same state)
                    corr = mc_.pair_correction(q);
                    dist = mc_.geometry().distance[q];
                    open = !(rsum - dist > 0.0) && !(corr > 0.0);
                    if (!open) dv = row3(mc_.geometry().rel_velocity.data(), q);
                } else {
                    d = xi - row3(X, j);
                    dv = vi - row3(V, j);
                    box_.minimum_image(d, dv);
                    const double dist2 = d.squaredNorm();
                    open = dist2 >= rsum * rsum;  // quick reject: no geometric contact
                    dist = open ? 0.0 : std::sqrt(dist2);
                }
                const double delta = rsum - dist;
                const double delta_law = delta + corr;
                if (open || !(delta_law > 0.0) || !(dist > 0.0)) {
                    // not in contact: no force, no torque, history reset
                    pair_force_[3 * q] = pair_force_[3 * q + 1] = pair_force_[3 * q + 2] = 0.0;
                    pair_fn_[q] = 0.0;
                    if constexpr (Friction) {
                        if (update_history)
                            pair_history_[3 * q] = pair_history_[3 * q + 1] =
                                pair_history_[3 * q + 2] = 0.0;
                        pair_torque_[3 * q] = pair_torque_[3 * q + 1] = pair_torque_[3 * q + 2] =
                            0.0;
                    }
                    if (!open && !(dist > 0.0))
                        my_ov.offer(std::numeric_limits<double>::infinity(), i, j);
                    continue;
                }
                ContactState cs;
                if constexpr (MC) cs.n = row3(mc_.geometry().normal.data(), q);
                else cs.n = d / dist;
                cs.delta = delta_law;
                const double li = ri - 0.5 * delta, lj = rj - 0.5 * delta;
                cs.v_rel = dv;
                if constexpr (Friction) cs.v_rel -= (li * wi + lj * row3(W, j)).cross(cs.n);
                cs.r_eff = ri * rj / rsum;
                const double mj = P.mass[j];
                cs.m_eff = mi * mj / (mi + mj);
                cs.mat = pair_mat_[P.material[i] * materials_.size() + P.material[j]];
                Vec3 xi_h;
                Vec3* hist = nullptr;
                if constexpr (Friction) {
                    xi_h = row3(pair_history_.data(), q);
                    hist = &xi_h;
                }
                const ContactResult r =
                    contact_force<Law, Friction>(law, cs, zeta, mu, ktr, tdamp, hist, dt);
                row3(pair_force_.data(), q) = r.force;
                fi += r.force;
                pair_fn_[q] = r.fn;
                if constexpr (Friction) {
                    if (update_history) row3(pair_history_.data(), q) = xi_h;
                    const Vec3 nxf = cs.n.cross(r.force);
                    ti += -li * nxf;
                    row3(pair_torque_.data(), q) = -lj * nxf;
                }
                my_ov.offer(delta / std::min(ri, rj), i, j);
                my_st.offer(dt * std::sqrt(r.stiffness / cs.m_eff), i, j);
            }
            row3(P.f.data(), i) = fi;
            row3(P.torque.data(), i) = ti;
        }
        ov[parallel::thread_id()] = my_ov;
        st[parallel::thread_id()] = my_st;
    }
    ArgMax o, s;
    for (int t = 0; t < nth; ++t) {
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

template <class Law, bool Friction, bool MC>
void Simulation::gather_stage(const Law& law, bool update_history) {
    StageClock clock(timers_, Stage::gather);
    Particles& P = work();
    const Index n = P.size();
    const int nw = static_cast<int>(walls_.size());
    const double zeta = zeta_, mu = model_.friction, ktr = model_.kt_ratio,
                 tdamp = model_.tangential_damping, dt = dt_;
    const int nth = parallel::max_threads();
    std::vector<ArgMax> ov(nth), st(nth);
#pragma omp parallel num_threads(nth) if (n >= parallel::kParallelMin)
    {
        ArgMax my_ov, my_st;
        if (parallel::thread_id() == 0) diag_.threads = parallel::team_size();
#pragma omp for schedule(static)
        for (Index k = 0; k < n; ++k) {
            const double mk = P.mass[k], rk = P.radius[k];
            // gravity + k's own row (pair stage), then the pairs where k is the j side
            Vec3 f = row3(P.f.data(), k);
            Vec3 t = row3(P.torque.data(), k);
            for (Index s = nl_.t_offsets[k]; s < nl_.t_offsets[k + 1]; ++s) {
                const Index q = nl_.t_pairs[s];
                f -= row3(pair_force_.data(), q);
                if constexpr (Friction) t += row3(pair_torque_.data(), q);
            }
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
                            wall_history_[3 * s] = wall_history_[3 * s + 1] =
                                wall_history_[3 * s + 2] = 0.0;
                    continue;
                }
                ContactState cs;
                cs.n = wl.normal;
                cs.delta = delta + corr;
                cs.v_rel = vk - wl.velocity;
                if constexpr (Friction) cs.v_rel -= (h * row3(P.omega.data(), k)).cross(cs.n);
                cs.r_eff = rk;
                cs.m_eff = mk;
                cs.mat = wall_mat_[P.material[k] * nw + w];
                Vec3 xi_h;
                Vec3* hist = nullptr;
                if constexpr (Friction) {
                    xi_h = row3(wall_history_.data(), s);
                    hist = &xi_h;
                }
                const ContactResult r =
                    contact_force<Law, Friction>(law, cs, zeta, mu, ktr, tdamp, hist, dt);
                row3(wall_force_.data(), s) = r.force;
                wall_fn_[s] = r.fn;
                f += r.force;
                if constexpr (Friction) {
                    if (update_history) row3(wall_history_.data(), s) = xi_h;
                    t += -h * cs.n.cross(r.force);
                }
                my_ov.offer(delta / rk, k, -(w + 1));
                my_st.offer(dt * std::sqrt(r.stiffness / cs.m_eff), k, -(w + 1));
            }
            if (drag_ > 0.0) {
                Vec3 vp = vk;  // peculiar velocity (drag must not fight an imposed shear)
                vp[0] -= box_.stream_velocity(xk[1]);
                f -= (mk * drag_) * vp;
                t -= (drag_ / P.inv_inertia[k]) * row3(P.omega.data(), k);
            }
            row3(P.f.data(), k) = f;
            row3(P.torque.data(), k) = t;
        }
        ov[parallel::thread_id()] = my_ov;
        st[parallel::thread_id()] = my_st;
    }
    ArgMax o{diag_.max_overlap_ratio, diag_.overlap_a, diag_.overlap_b};
    ArgMax s{diag_.max_omega_dt, diag_.stiff_a, diag_.stiff_b};
    for (int t = 0; t < nth; ++t) {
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
