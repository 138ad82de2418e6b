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

void Simulation::set_patch_kernel(int material, const PatchKernelTable& table) {
    if (material < 0 || material >= static_cast<int>(materials_.size()))
        throw InputError("set_patch_kernel: no material " + std::to_string(material));
    table.validate("set_patch_kernel(material " + std::to_string(material) + ")");
    if (patch_tables_.size() < materials_.size()) patch_tables_.resize(materials_.size());
    patch_tables_[material] = table;
    patch_tables_[material].prepare();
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
        p_.set_mass(q, sphere_mass(rho, r[k]));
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
        p_.set_mass(k, sphere_mass(rho, r[k]));
    }
    copy_statics();
    nl_.dirty = true;
    forces_valid_ = false;
}

void Simulation::set_masses(const double* m) {
    for (Index k = 0; k < p_.size(); ++k)
        if (!(m[k] > 0.0) || !std::isfinite(m[k]))
            throw InputError("particle " + std::to_string(k) + ": mass must be finite and > 0");
    for (Index k = 0; k < p_.size(); ++k) p_.set_mass(k, m[k]);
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
    return McContext{work(),
                     nl_,
                     box_,
                     walls_,
                     materials_,
                     pair_mat_,
                     wall_mat_,
                     patch_tables_,
                     pair_fn_,
                     wall_fn_,
                     zeta_,
                     step_,
                     sorted_ ? order_ : identity};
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
    if (ledger_.on) accumulate_energy();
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

// "particle u (id i)" for internal index k: how every error names a particle
std::string Simulation::describe(Index k) const {
    return "particle " + std::to_string(to_user(k)) + " (id " + std::to_string(work().id[k]) + ")";
}

void Simulation::handle_lost(const LostCount& count) {
    const Particles& P = work();
    const Index n = P.size();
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
    throw SimulationError("lost particles: " + describe(k0) + " left the box at " + where + more +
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
    if (bad < n)
        throw SimulationError("non-finite position/velocity of " + describe(bad) + " at step " +
                                  std::to_string(step_) + "; reduce dt or check the input",
                              step_, to_user(bad), -1, "nan");
    if (diag_.max_overlap_ratio > max_overlap_ratio_) {
        const Index a = diag_.overlap_a, b = diag_.overlap_b;
        const std::string other = b >= 0 ? describe(b) : "wall " + std::to_string(-b - 1);
        throw SimulationError("overlap/radius " + fmt(diag_.max_overlap_ratio) +
                                  " exceeds the guard " + fmt(max_overlap_ratio_) + " between " +
                                  describe(a) + " and " + other + " at step " +
                                  std::to_string(step_),
                              step_, to_user(a), b >= 0 ? to_user(b) : -1, "overlap",
                              b >= 0 ? -1 : static_cast<int>(-b - 1));
    }
}

}  // namespace mcdem
