// mcdem/multicontact.hpp — the multi-contact (MC) correction: Boussinesq kernel, options of
// the standard model (Brodu, Dijksman & Behringer, Phys. Rev. E 91 (2015) 032201) and of the
// advanced model with the MPR switch (Ghods, Poorsolhjouy, Gonzalez & Radl, Powder Technol.
// 401 (2022) 117288).
//
// Every contact c of particle i sees an effective overlap increased by the normal surface
// displacement that the OTHER contacts k of i cause at c (a point load on a half-space,
// Boussinesq 1885; Johnson 1985 §3.2):
//
//   delta_{k->c} = -gamma (1+nu) F_k / (2 pi E d_kc) * [ (n_k·u_kc)(n_c·u_kc)
//                   + (3-4 nu) n_k·n_c - (1-2 nu) ((n_k + u_kc)·n_c) / (1 + n_k·u_kc) ]
//
//   n_k, n_c  unit normals pointing INTO particle i (direction of the compressive load) [-]
//   u_kc      unit vector from contact point k to contact point c [-]
//   d_kc      distance between the contact points [m]
//   E, nu     Young's modulus [Pa] and Poisson ratio of particle i (not effective values)
//   F_k       normal force magnitude at contact k [N];   gamma  empirical prefactor [-]
//
// The pair (i, j) then uses  delta_eff = delta + w_i(c) + w_j(c),  w_i(c) = sum_{k != c}
// delta^{(i)}_{k->c}; walls are contacts of the particle and get their own correction.
// Contact points (MCContactPoints): `lens` (default) puts them at the middle of the overlap
// lens (particle–particle: r_i - delta/2 from the centre along the normal) or on the wall plane
// (particle–wall: r_i - delta), i.e. on the deformed surface; `surface` puts them on the
// UNDEFORMED sphere surface (r_i from the centre), the convention of the closed form above and of
// the nonlocal reference's single-sphere targets (mcdem.reference NonlocalSolver,
// contact_points="surface"). The two differ by O(delta/R) in d_kc: for one sphere between two
// platens at delta/R = 0.1 (nu = 0.5, gamma = 1) the quasi-static force is 0.07342 E R^2 (lens)
// against 0.07113 E R^2 (surface), at 0.2: 0.2600 against 0.2282.
//
// Degenerate geometry, handled explicitly:
//   * d_kc -> 0: the point load is spread over contact k's Hertz patch, so the kernel is
//     evaluated at d = max(d_kc, a_k) with a_k = sqrt(R*_k delta_k) the patch radius (inside a
//     Hertz patch the true displacement is finite, of the order of the point-load value at
//     d ~ a_k). If also a_k = 0 the contact carries no force and contributes nothing.
//   * 1 + n_k·u_kc -> 0 (c "behind" k, outside the body — impossible for points on a convex
//     surface, where n_k·u_kc >= 0): the denominator is floored at kMinDenominator = 0.5.
//   * nu = 0.5: the last term vanishes identically (its coefficient is computed exactly).
//   * zero-force contacts (F_k <= 0) contribute nothing and cost nothing. A contact enters the
//     aggregation (as a target) only while it is real: geometric overlap delta > 0 or a
//     positive force in the source forces (so a contact held open by the correction alone
//     stays in); neighbour-list pairs that are merely within the skin cost nothing.
//
// The stage (MultiContactStage, below) runs between the neighbour refresh and the pair forces:
//   1. geometry: per pair, the minimum-image normal, overlap, relative and normal velocity and
//      distance (McPairGeometry), reused by the pair forces (one pass over the pairs);
//   2. aggregation: per particle, its real contacts (row pairs, transposed pairs, walls) are
//      gathered into SoA scratch and every unordered pair of them gets the kernel in both
//      directions; each particle writes only its own side's correction slots (pair_corr(q, 0)
//      on the i side, (q, 1) on the j side, wall_corr(k*W + w)), so no atomics;
//   3. implicit mode: a Jacobi fixed point F <- f(delta + K F) over the whole system, the
//      kernel matrices cached for the step (the geometry is fixed; the sphere_patch kernel,
//      which depends on the forces, rebuilds them on every iterate), each iteration a
//      per-particle mat-vec plus one pass over the pairs for the normal forces.
// Cost of 2: per particle with m real contacts, m(m-1)/2 kernel geometries (d, u, n_k.n_c are
// shared by k->c and c->k), one sqrt and one to three divisions each, no allocation.
//
// Closed form on a sphere (both contacts on the surface at angle theta, s = sin(theta/2)):
//   delta_{k->c} = -gamma (1+nu) F_k B / (4 pi E R s),  B = 2-2nu + 2(1-2nu)s - (7-8nu)s^2.
#pragma once

#include "mcdem/box.hpp"
#include "mcdem/materials.hpp"
#include "mcdem/neighbor.hpp"
#include "mcdem/particles.hpp"
#include "mcdem/timers.hpp"
#include "mcdem/types.hpp"

#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

namespace mcdem {

enum class MCMode { explicit_lag, implicit };     // F_k from the last step, or a fixed point
enum class MprScope { sum, term };                // test the summed correction, or each term
enum class MprSide { per_side, combined };        // each particle's side, or both sides together
enum class MprSign { signed_value, absolute };    // compare w, or |w|, with delta_max
enum class MprAction { fallback, cap };           // drop the correction, or clip it at delta_max
enum class MCContactPoints { lens, surface };     // deformed (lens middle / wall) or undeformed
enum class MCKernel { halfspace, sphere_patch };  // Boussinesq point load, or PatchKernelTable
// Where a contact starts: where the undeformed spheres meet (delta = 0; the correction is
// then already on, so the force jumps from 0 to F(w)), or where the deformed surfaces meet
// (delta + w = 0: every neighbour-list pair and wall is a target, the force starts at 0).
enum class MCOnset { geometric, deformed };
// One aggregation pass: evaluate the kernels (direct), also cache them for the step (build,
// implicit mode: the geometry is fixed over the Jacobi iterations), or use the cache (apply).
enum class MCPass { direct, build, apply };

struct MultiContactParams {
    bool enabled = false;
    double gamma = 1.0;  // prefactor [-]
    MCMode mode = MCMode::explicit_lag;
    // Advanced MC: delta_max = mpr * r_i. Infinity = standard MC (no switch).
    double mpr = std::numeric_limits<double>::infinity();
    MprScope scope = MprScope::sum;
    MprSide side = MprSide::per_side;
    MprSign sign = MprSign::signed_value;
    MprAction action = MprAction::fallback;
    MCContactPoints contact_points = MCContactPoints::lens;
    MCKernel kernel = MCKernel::halfspace;
    double tolerance = 1e-10;     // implicit: max |dF| / max F [-]
    int max_iterations = 200;     // implicit: Jacobi iterations per step
    double relaxation = 1.0;      // implicit: under-relaxation of the Jacobi update
    double runaway_ratio = 0.25;  // stop when any |w| / r exceeds this [-]
    // Explicit mode: each particle's kernel matrix K(s -> c) is kept across steps and
    // recomputed at steps with step % kernel_refresh == 0, at once when the particle's set of
    // real contacts changes, and after a neighbour-list rebuild; in between the stage is a
    // per-particle mat-vec with the cached matrix. 1 = recompute every step (exact).
    int kernel_refresh = 1;
    // The sphere_patch closure derived from an energy (Row terms in multicontact.cpp): the
    // correction is the gradient of each sphere's complementary energy (the patch coupling
    // G(theta, alpha_eff) between its contacts, the own-load S(alpha)), which adds to the
    // non-conservative closure the term of G's dependence on the patch radii, and the
    // forces conjugate to its dependence on the angles between the contacts act on the
    // sphere and its neighbours (three-body, momentum and angular momentum conserving). The
    // field is then a gradient; exactly so in the implicit mode with elastic sources
    // (the explicit mode's sources are a step old).
    bool conservative = false;
    // MCOnset::deformed: no jump at contact onset; with the conservative closure the only
    // way to an energy-conserving dynamics (docs/dense.rst, "An energy for the patch closure")
    MCOnset onset = MCOnset::geometric;

    bool advanced() const { return std::isfinite(mpr); }

    void validate() const {
        if (!enabled) return;
        if (!(gamma >= 0.0) || !std::isfinite(gamma))
            throw InputError("multicontact: gamma must be finite and >= 0, got " +
                             std::to_string(gamma));
        if (!(mpr > 0.0)) throw InputError("multicontact: mpr must be > 0 (inf = standard MC)");
        if (!(tolerance > 0.0)) throw InputError("multicontact: tolerance must be > 0");
        if (max_iterations < 1) throw InputError("multicontact: max_iterations must be >= 1");
        if (!(relaxation > 0.0 && relaxation <= 1.0))
            throw InputError("multicontact: relaxation must be in (0, 1]");
        if (!(runaway_ratio > 0.0)) throw InputError("multicontact: runaway_ratio must be > 0");
        if (kernel_refresh < 1)
            throw InputError("multicontact: kernel_refresh must be >= 1, got " +
                             std::to_string(kernel_refresh));
        if (kernel_refresh > 1 && kernel == MCKernel::sphere_patch)
            throw InputError("multicontact: kernel_refresh > 1 is not available with the "
                             "sphere_patch kernel (its kernels depend on the contact forces)");
        if (conservative && kernel != MCKernel::sphere_patch)
            throw InputError("multicontact: conservative needs the sphere_patch kernel (the "
                             "half-space kernel is not symmetric in its two contacts, so no "
                             "energy has it as its gradient)");
        if (conservative && advanced())
            throw InputError("multicontact: conservative has no MPR switch (a switched "
                             "closure is not a gradient)");
        if (kernel_refresh > 1 && mode != MCMode::explicit_lag)
            throw InputError("multicontact: kernel_refresh > 1 needs the explicit mode (the "
                             "implicit mode builds its kernel cache once per step)");
    }
};

constexpr double kMinDenominator = 0.5;

// The patch-averaged finite-sphere kernel of one material (MCKernel::sphere_patch), E = R =
// gamma = 1 (mcdem/data/patch_kernel.npz, reference/lattice.py for the derivation):
//
//   delta_{k->c} = gamma F_k / (E r) * G(theta_kc, alpha_eff),   alpha_eff^2 = (alpha_k^2 +
//   alpha_c^2) / 2,   own load: delta_{c->c} = gamma F_c / (E r) * S(alpha_c),
//
//   G(theta, alpha)  the double Hertz-pressure-weighted mean, over two contact patches of chord
//                    radius alpha r whose axes make the angle theta, of the finite-sphere
//                    point-load kernel g = Boussinesq on the sphere + the FEM's finite-size
//                    remainder (sphere_kernel.npz) [-]
//   S(alpha)         the same mean of the remainder over one patch (the half-space part of a
//                    contact's own load is the Hertz law itself) [-]
//   alpha = a / r    a = (3 F R* / (4 E*))^(1/3), the Hertz contact radius of the source force
//                    (a contact without force: sqrt(R* delta)) [-]
//
// The point-load superposition of the half-space and of the finite sphere loses its fixed point
// once a / r ~ 0.3-0.45 (phi 0.72-0.88 in a simple-cubic lattice); the patch mean stays within
// 1-4 % of the lattice FEM to phi 0.95 (docs/dense.rst). The tables are set per material by the
// Python layer (Simulation.set_patch_kernel). Uniform grids from 0: theta every dtheta [rad],
// alpha every dalpha; bilinear, theta clamped to [max(kMinTheta, alpha_eff), pi] (closer
// contacts overlap their patches: a regularisation, like d = max(d, a) of the half-space
// kernel), alpha to the grid.
struct PatchKernelTable {
    static constexpr double kMinTheta = 2.0 * M_PI / 180.0;
    int n_theta = 0, n_alpha = 0;
    double dtheta = 0.0, dalpha = 0.0;
    double c_log = 0.0;            // S = self_reg(alpha) + c_log ln(max(alpha, 1e-4))
    std::vector<double> coupling;  // (n_theta x n_alpha) G
    std::vector<double> self_reg;  // (n_alpha)

    bool empty() const { return coupling.empty(); }
    double coupling_at(double cos_theta, double alpha) const {
        const double th = std::acos(std::min(1.0, std::max(-1.0, cos_theta)));
        const double t = std::max(th, std::max(kMinTheta, alpha)) / dtheta;
        const double u = std::min(std::max(alpha, 0.0) / dalpha, n_alpha - 1.0);
        const int it = std::min(static_cast<int>(t), n_theta - 2);
        const int ia = std::min(static_cast<int>(u), n_alpha - 2);
        const double ft = std::min(t - it, 1.0), fa = u - ia;
        const double* g0 = &coupling[static_cast<std::size_t>(it) * n_alpha + ia];
        const double* g1 = g0 + n_alpha;
        return (1.0 - ft) * ((1.0 - fa) * g0[0] + fa * g0[1]) +
               ft * ((1.0 - fa) * g1[0] + fa * g1[1]);
    }
    double self_at(double alpha) const {
        const double u = std::min(std::max(alpha, 0.0) / dalpha, n_alpha - 1.0);
        const int ia = std::min(static_cast<int>(u), n_alpha - 2);
        const double fa = u - ia;
        return (1.0 - fa) * self_reg[ia] + fa * self_reg[ia + 1] +
               c_log * std::log(std::max(alpha, 1e-4));
    }
    // The conservative closure (MultiContactParams::conservative) needs G with continuous
    // first derivatives (its correction is dW*/dF, which involves dG/dalpha, and its
    // three-body forces dG/dtheta): bicubic Hermite with Catmull-Rom slopes, the grid
    // mirrored at theta = 0 and pi and at alpha = 0 (G is even there), extrapolated linearly
    // past the last alpha node for the slope; alpha held at the grid's end beyond it, theta at
    // max(kMinTheta, alpha) below it, as coupling_at. Returns G and dG/dcos(theta),
    // dG/dalpha; dG/dcos = -(dG/dtheta) / sin(theta) stays finite at theta -> pi (dG/dtheta
    // -> 0 linearly there) and is 0 where theta is held.
    double coupling_smooth(double cos_theta, double alpha, double& g_cos, double& g_alpha) const {
        const double c = std::min(1.0, std::max(-1.0, cos_theta));
        const double th = std::acos(c);
        const double lo = std::max(kMinTheta, alpha);
        const bool clamped = th < lo;
        const double tq = (clamped ? lo : th) / dtheta;
        double u = std::max(alpha, 0.0) / dalpha;
        const bool a_in = u < n_alpha - 1.0;
        u = std::min(u, n_alpha - 1.0);
        const int it = std::min(static_cast<int>(tq), n_theta - 2);
        const int ia = std::min(static_cast<int>(u), n_alpha - 2);
        const double t = std::min(tq - it, 1.0), fa = u - ia;
        auto node = [&](int row, int col) {  // the mirrored / extrapolated grid
            if (row < 0) row = -row;
            if (row > n_theta - 1) row = 2 * (n_theta - 1) - row;
            if (col < 0) col = -col;
            if (col > n_alpha - 1)
                return 2.0 * coupling[static_cast<std::size_t>(row) * n_alpha + n_alpha - 1] -
                       coupling[static_cast<std::size_t>(row) * n_alpha + n_alpha - 2];
            return coupling[static_cast<std::size_t>(row) * n_alpha + col];
        };
        // Hermite weights of y(t) on [y1, y2] with slopes (y2 - y0)/2, (y3 - y1)/2 per cell,
        // and of dy/dt
        auto weights = [](double x, double* w, double* dw) {
            const double x2 = x * x, x3 = x2 * x;
            const double h00 = 2 * x3 - 3 * x2 + 1, h10 = x3 - 2 * x2 + x, h01 = -2 * x3 + 3 * x2,
                         h11 = x3 - x2;
            const double d00 = 6 * x2 - 6 * x, d10 = 3 * x2 - 4 * x + 1, d01 = -d00,
                         d11 = 3 * x2 - 2 * x;
            w[0] = -0.5 * h10;
            w[1] = h00 - 0.5 * h11;
            w[2] = h01 + 0.5 * h10;
            w[3] = 0.5 * h11;
            dw[0] = -0.5 * d10;
            dw[1] = d00 - 0.5 * d11;
            dw[2] = d01 + 0.5 * d10;
            dw[3] = 0.5 * d11;
        };
        double wt[4], dwt[4], wa[4], dwa[4];
        weights(t, wt, dwt);
        weights(fa, wa, dwa);
        double g = 0.0, g_t = 0.0, g_a = 0.0;
        const bool interior = it >= 1 && it + 2 <= n_theta - 1 && ia >= 1 && ia + 2 <= n_alpha - 1;
        for (int r = 0; r < 4; ++r) {
            double v = 0.0, va = 0.0;
            if (interior) {  // no mirrored node: the row read straight
                const double* y =
                    &coupling[static_cast<std::size_t>(it - 1 + r) * n_alpha + ia - 1];
                for (int q = 0; q < 4; ++q) {
                    v += wa[q] * y[q];
                    va += dwa[q] * y[q];
                }
            } else {
                for (int q = 0; q < 4; ++q) {
                    const double y = node(it - 1 + r, ia - 1 + q);
                    v += wa[q] * y;
                    va += dwa[q] * y;
                }
            }
            g += wt[r] * v;
            g_t += dwt[r] * v;
            g_a += wt[r] * va;
        }
        const double g_th = g_t / dtheta;
        g_alpha = a_in ? g_a / dalpha : 0.0;
        if (clamped) {
            // theta held at max(kMinTheta, alpha): no theta dependence; through alpha when
            // alpha sets the clamp
            g_cos = 0.0;
            if (alpha > kMinTheta) g_alpha += g_th;
        } else {
            const double sn = std::sqrt(std::max(0.0, 1.0 - c * c));
            g_cos = sn > 1e-12 ? -g_th / sn : 0.0;
        }
        return g;
    }
    // I(alpha) = int_0^alpha x^5 S(x) dx, exact for the piecewise-linear self_reg (held at its
    // last value beyond the grid) plus c_log ln(max(x, 1e-4)): the conservative closure's
    // own-load energy (the complementary energy of a force whose patch grows as F^(1/3)).
    // self_prefix (prepare()) holds the linear part at the nodes.
    std::vector<double> self_prefix;  // (n_alpha) int_0^{alpha_i} x^5 S_lin dx

    void prepare() {
        self_prefix.assign(n_alpha, 0.0);
        for (int i = 0; i + 1 < n_alpha; ++i)
            self_prefix[i + 1] = self_prefix[i] + linear_part(i, i * dalpha, (i + 1) * dalpha);
    }
    double self_integral(double alpha) const {
        const double a = std::max(alpha, 0.0);
        const double xe = (n_alpha - 1) * dalpha;
        double acc;
        if (a >= xe) {
            acc = self_prefix[n_alpha - 1] + self_reg[n_alpha - 1] * (p6(a) - p6(xe)) / 6.0;
        } else {
            const int i = std::min(static_cast<int>(a / dalpha), n_alpha - 2);
            acc = self_prefix[i] + linear_part(i, i * dalpha, a);
        }
        constexpr double kFloor = 1e-4;
        const double lf = std::log(kFloor);
        auto log_part = [&](double x) { return p6(x) * (std::log(x) / 6.0 - 1.0 / 36.0); };
        if (a <= kFloor) acc += c_log * lf * p6(a) / 6.0;
        else acc += c_log * (lf * p6(kFloor) / 6.0 + log_part(a) - log_part(kFloor));
        return acc;
    }
    static double p6(double x) {
        const double x3 = x * x * x;
        return x3 * x3;
    }
    // int_x0^x1 x^5 (self_reg linear on cell i) dx
    double linear_part(int i, double x0, double x1) const {
        const double b = (self_reg[i + 1] - self_reg[i]) / dalpha,
                     a0 = self_reg[i] - b * i * dalpha;
        return a0 * (p6(x1) - p6(x0)) / 6.0 + b * (p6(x1) * x1 - p6(x0) * x0) / 7.0;
    }
    void validate(const std::string& who) const {
        if (n_theta < 2 || n_alpha < 2 || !(dtheta > 0.0) || !(dalpha > 0.0) ||
            coupling.size() != static_cast<std::size_t>(n_theta) * n_alpha ||
            self_reg.size() != static_cast<std::size_t>(n_alpha))
            throw InputError(who + ": malformed patch kernel table");
        if ((n_theta - 1) * dtheta < M_PI * (1.0 - 1e-12))
            throw InputError(who + ": patch kernel table must cover theta in [0, pi]");
        for (double v : coupling)
            if (!std::isfinite(v)) throw InputError(who + ": non-finite patch kernel value");
    }
};

// The stage's contact numbering, one int64 per contact over [pair forces (P) | wall forces
// (N*W)]: pair q of the neighbour list is q, the contact of particle k with wall w (slot
// s = k*W + w) is P + s. The implicit iterate, the step kernels and the checkpointed kernel
// cache (checkpoint.hpp) hold contacts in this numbering; only this type encodes or decodes it.
struct ContactNumbering {
    std::int64_t n_pairs = 0;  // P
    std::int64_t n_walls = 0;  // W

    std::int64_t pair(Index q) const { return q; }
    std::int64_t wall_slot(std::size_t s) const { return n_pairs + static_cast<std::int64_t>(s); }
    bool is_wall(std::int64_t f) const { return f >= n_pairs; }
    std::int64_t slot(std::int64_t f) const { return f - n_pairs; }  // wall contact: k*W + w
    Index particle(std::int64_t f) const {                           // wall contact: its particle k
        return static_cast<Index>(slot(f) / n_walls);
    }
    int wall(std::int64_t f) const { return static_cast<int>(slot(f) % n_walls); }  // its wall w
};

// Explicit-mode kernel cache across steps (MultiContactParams::kernel_refresh > 1), per
// particle: its real contacts when the matrix was built (ContactNumbering) and the matrix K(s -> c)
// per unit source force, row c, m x m, zero diagonal [m/N]. Valid only for the neighbour list,
// sizes and kernel parameters of `sig` (a rebuild renumbers the pairs); part of the checkpoint
// (RestartState, checkpoint.hpp) so that a restarted run refreshes at the same steps with the same
// matrices.
struct MCKernelCache {
    bool valid = false;
    std::int64_t n_builds = -1, n = -1, n_pairs = -1, n_walls = -1;
    double gamma = 0.0;
    int contact_points = -1;
    std::vector<std::vector<std::int64_t>> f;
    std::vector<std::vector<double>> k;
};

// The implicit mode's kernels of one step (the geometry is fixed over its Jacobi
// iterations): per particle with >= 2 real contacts, its contacts and kernel matrix.
struct MCStepKernels {
    std::vector<std::int64_t> row_offset;     // (N + 1) into force / slot / overlapping
    std::vector<std::int64_t> matrix_offset;  // (N + 1) into kernel
    std::vector<std::int64_t> force;          // contacts (ContactNumbering)
    std::vector<double*> slot;                // where this side's correction goes
    std::vector<char> overlapping;            // geometric overlap > 0
    std::vector<double> kernel;               // row c of particle k: K(s -> c) [m/N]
};

// Per-pair geometry of the current state, computed once per evaluation by the MC stage
// (minimum image, same arithmetic as Simulation::pair_geometry) and reused by the implicit
// normal forces and the pair forces. Indexed by the neighbour-list pair q; d = x_i - x_j.
struct McPairGeometry {
    std::vector<double> normal;           // (P x 3) unit normal n = d / |d|, j -> i [-]
    std::vector<double> overlap;          // (P) geometric overlap r_i + r_j - |d| [m]
    std::vector<double> normal_velocity;  // (P) v_n = dv . n [m/s]
    std::vector<double> rel_velocity;     // (P x 3) dv = v_i - v_j (image velocity) [m/s]
    std::vector<double> distance;         // (P) |d| [m]

    void resize(std::size_t np) {
        normal.resize(3 * np, 0.0);
        overlap.resize(np, 0.0);
        normal_velocity.resize(np, 0.0);
        rel_velocity.resize(3 * np, 0.0);
        distance.resize(np, 0.0);
    }
};

// What the last evaluation of the stage found (Simulation::diagnostics reports it).
struct McDiagnostics {
    double max_ratio = 0.0;          // max correction / r over contact sides [-]
    Index particle = -1;             // where (internal index)
    std::int64_t n_switched = 0;     // contact sides that fell back to pairwise (MPR switch)
    double implicit_residual = 0.0;  // last fixed-point residual (implicit mode)
    int implicit_iterations = 0;
    double implicit_relaxation = 1.0;  // relaxation the last step ended with (halved on stalls)
};

// What the stage reads from the simulation, all in internal order (Simulation's working copy).
struct McContext {
    const Particles& p;
    const NeighborList& nl;
    const Box& box;
    const std::vector<Wall>& walls;
    const std::vector<Material>& materials;
    const std::vector<PairMaterial>& pair_mat;          // (M x M) mixed constants
    const std::vector<PairMaterial>& wall_mat;          // (M x W)
    const std::vector<PatchKernelTable>& patch_tables;  // (M) MCKernel::sphere_patch
    const std::vector<double>& pair_fn;                 // (P) normal force of each pair at the last
                                         //   evaluation [N]: the explicit mode's (lagged)
                                         //   sources, the implicit mode's start
    const std::vector<double>& wall_fn;  // (N*W) the same for the wall contacts [N]
    double zeta;                         // damping ratio of the normal law [-]
    std::int64_t step;
    const std::vector<Index>& order;  // internal -> user index (empty: identity), for
                                      //   the particles an error names
};

// The multi-contact stage: its options and every array it owns, by name. Sizes: P pairs of
// the neighbour list, N*W (particle, wall) slots (index k*W + w); all empty while disabled.
// Its sources, the normal forces of the last evaluation, are the force stages' output
// (Simulation, McContext::pair_fn / wall_fn).
//   pair_corr (P x 2)  correction of the i side and of the j side of each pair [m]
//   wall_corr (N*W)    correction of each wall contact [m]
//   geometry           McPairGeometry of the current state
//   the implicit mode's per-step kernel cache and iterate forces, the explicit mode's
//   kernel cache across steps (kernel_refresh > 1)
class MultiContactStage {
public:
    MultiContactStage() = default;
    explicit MultiContactStage(const MultiContactParams& p) : params_(p) {}

    const MultiContactParams& params() const { return params_; }
    bool enabled() const { return params_.enabled; }
    void set_params(const MultiContactParams& p) { params_ = p; }
    // Size the arrays for np pairs and nwc (particle, wall) slots (new entries 0); all freed
    // when disabled.
    void resize(std::size_t np, std::size_t nwc);

    // Geometry, corrections (and, implicit, the fixed point) for the current state. Throws
    // SimulationError (kind "multicontact") on a runaway or a failed fixed point.
    template <class Law>
    void run(const Law& law, const McContext& ctx, StageTimers& timers);

    const McPairGeometry& geometry() const { return geo_; }
    double pair_correction(Index q) const { return pair_corr_[2 * q] + pair_corr_[2 * q + 1]; }
    std::vector<double>& pair_corr() { return pair_corr_; }
    const std::vector<double>& pair_corr() const { return pair_corr_; }
    std::vector<double>& wall_corr() { return wall_corr_; }
    const std::vector<double>& wall_corr() const { return wall_corr_; }
    MCKernelCache& kernel_cache() { return kcache_; }
    const MCKernelCache& kernel_cache() const { return kcache_; }
    const McDiagnostics& diagnostics() const { return diag_; }
    // Conservative closure (MultiContactParams::conservative), after run(): the force on the
    // neighbour of side (q, side) from its particle's contact angles, row 2q + side [N]
    // (the particle itself gets minus it), and the closure's energy beyond the normal law's
    // energy at the effective overlaps, sum_k U_k [J]. Empty / 0 otherwise.
    bool conservative() const { return params_.enabled && params_.conservative; }
    const std::vector<double>& conjugate() const { return conj_; }
    double closure_energy() const { return closure_energy_; }

private:
    // 1. geometry: McPairGeometry of the current state (one pass over the pairs)
    void compute_geometry(const McContext& ctx);
    // 2. aggregation: corrections w from the source forces fn_pair (P), fn_wall (N*W), with the
    // MPR switch; pass: kernels evaluated (direct), also kept for the step (build), or the
    // step's kernels applied (apply). Throws on a runaway correction.
    void aggregate(const McContext& ctx, const double* fn_pair, const double* fn_wall,
                   MCPass pass = MCPass::direct);
    // the step kernel cache's layout: which particles have >= 2 real contacts, the offsets
    void plan_step_cache(const McContext& ctx, const double* fn_pair, const double* fn_wall);
    // explicit kernel cache (kernel_refresh > 1): reset it if it belongs to another neighbour
    // list / size / gamma; returns whether every row is rebuilt at this step
    bool refresh_kernel_cache(const McContext& ctx);
    // combined MPR switch (MprSide::combined): the switch on w_i + w_j of each pair, and on
    // each wall correction, after both sides are summed; returns the contacts switched
    std::int64_t combined_switch(const McContext& ctx);
    // 3. implicit mode: the Jacobi fixed point F <- f(delta + K F) of the step (iterates in
    // iterate_); leaves the corrections of the converged forces
    template <class Law>
    void implicit_fixed_point(const Law& law, const McContext& ctx);
    // Implicit mode: normal forces f(delta + corrections) of every pair and wall contact;
    // returns the largest |F| and the index with the largest change against the iterate.
    // zeta: the damping ratio (0: the elastic law, the conservative closure's sources).
    template <class Law>
    double normal_forces(const Law& law, const McContext& ctx, double* fn_pair, double* fn_wall,
                         Index& worst, double zeta) const;
    // MultiContactParams::conservative: the forces conjugate to the angles between each
    // particle's contacts (conj_) and the closure's energy, from these sources
    void conjugate_pass(const McContext& ctx, const double* fn_pair, const double* fn_wall);
    [[noreturn]] void fixed_point_failure(const McContext& ctx, double residual, int iterations,
                                          Index worst, double omega) const;

    MultiContactParams params_;
    McPairGeometry geo_;
    std::vector<double> pair_corr_, wall_corr_;
    std::vector<double> iterate_;  // implicit: iterate and new forces (2 (P + N*W)) [N]
    MCStepKernels step_cache_;     // implicit mode, one step
    MCKernelCache kcache_;         // explicit mode, across steps
    McDiagnostics diag_;
    std::vector<double> conj_;     // conservative: (2P x 3) force on each side's neighbour [N]
    std::vector<double> energy_;   // conservative: (N) each particle's closure energy U_k [J]
    double closure_energy_ = 0.0;  // conservative: sum_k U_k [J]
};

// delta_{k->c} / F_k [m/N]: Boussinesq kernel of the formula above. x_k, x_c are the contact
// points (any common origin); a_k is contact k's patch radius (regularisation of d -> 0).
inline double boussinesq_influence(const Vec3& n_k, const Vec3& n_c, const Vec3& x_k,
                                   const Vec3& x_c, double a_k, double youngs_modulus,
                                   double poisson_ratio, double gamma) {
    const Vec3 dvec = x_c - x_k;
    const double d_true = dvec.norm();
    const double d = std::max(d_true, a_k);
    if (!(d > 0.0)) return 0.0;
    // direction: the true one where defined; for coincident points any tangent direction
    // gives the same patch-averaged value to leading order, we use the true one if > 0.
    Vec3 u;
    if (d_true > 0.0) {
        u = dvec / d_true;
    } else {
        // coincident contact points: pick a unit vector orthogonal to n_k
        const Vec3 t = std::abs(n_k[0]) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
        u = (t - t.dot(n_k) * n_k).normalized();
    }
    const double nu = poisson_ratio;
    const double a = n_k.dot(u), b = n_c.dot(u), c = n_k.dot(n_c);
    const double denom = std::max(1.0 + a, kMinDenominator);
    const double bracket = a * b + (3.0 - 4.0 * nu) * c - (1.0 - 2.0 * nu) * (c + b) / denom;
    return -gamma * (1.0 + nu) / (2.0 * M_PI * youngs_modulus * d) * bracket;
}

}  // namespace mcdem
