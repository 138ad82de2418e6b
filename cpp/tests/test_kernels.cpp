// C++ unit tests of the stateless kernels: normal laws, damping maps, tangential spring,
// the composed contact kernel and the Boussinesq influence kernel. Physics identities, not
// stored numbers: F = dU/d(delta), S = dF/d(delta), Newton's third law, the Coulomb cap,
// objectivity of the history rotation, exactness of the restitution map, the sphere closed
// form of the Boussinesq kernel under random rotations.
#include "check.hpp"

#include "mcdem/contact/model.hpp"
#include "mcdem/materials.hpp"
#include "mcdem/multicontact.hpp"

#include <random>
#include <string>

using namespace mcdem;

namespace {

std::mt19937_64& rng() {
    static std::mt19937_64 g(20240611);
    return g;
}
double uniform(double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng()); }
Vec3 random_unit() {
    std::normal_distribution<double> n(0.0, 1.0);
    Vec3 v(n(rng()), n(rng()), n(rng()));
    return v.normalized();
}
Mat3 random_rotation() {
    std::normal_distribution<double> n(0.0, 1.0);
    Eigen::Quaterniond q(n(rng()), n(rng()), n(rng()), n(rng()));
    q.normalize();
    return q.toRotationMatrix();
}
PairMaterial some_material() {
    Material a{1.0e6, 0.3, 1000.0}, b{3.0e6, 0.45, 1000.0};
    return mix(a, b);
}

// Independent integration of a head-on collision m x'' = -F(x) - c(x) x' with velocity
// Verlet at a fine step; returns the exit speed ratio (the restitution). Used to check the
// engine's restitution map against a different integrator.
template <class Law>
double measured_restitution(const Law& law, const PairMaterial& m, double r_eff, double m_eff,
                            double zeta, double v0, double t_contact) {
    auto acc = [&](double xx, double vv) {
        if (xx < 0.0) return 0.0;  // x = 0 at the start is in contact
        const double s = law.stiffness(m, r_eff, xx);
        return (-law.force(m, r_eff, xx) - zeta * std::sqrt(m_eff * s) * vv) / m_eff;
    };
    double h = t_contact / 2.0e4;
    double x = 0.0, v = v0;
    for (int s = 0; s < 10000000; ++s) {  // classical RK4
        const double k1x = v, k1v = acc(x, v);
        const double k2x = v + 0.5 * h * k1v, k2v = acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v);
        const double k3x = v + 0.5 * h * k2v, k3v = acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v);
        const double k4x = v + h * k3v, k4v = acc(x + h * k3x, v + h * k3v);
        const double xn = x + h / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x);
        const double vn = v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v);
        if (xn <= 0.0) {
            // the force jumps at x = 0 (damping is finite there): refine the step at the
            // crossing, then interpolate v linearly
            if (h > t_contact * 1e-9) {
                h *= 0.1;
                continue;
            }
            const double w = x / (x - xn);
            return -(v + w * (vn - v)) / v0;
        }
        x = xn;
        v = vn;
    }
    return -1.0;
}

}  // namespace

// ---------------------------------------------------------------- normal laws ----------

TEST(hertz_analytic_value) {
    const PairMaterial m = some_material();
    const double r_eff = 0.004, delta = 1.0e-4;
    const double expect = 4.0 / 3.0 * m.e_eff * std::sqrt(r_eff) * std::pow(delta, 1.5);
    CHECK_CLOSE(HertzLaw::force(m, r_eff, delta), expect, 1e-14);
    // explicit numbers: E* for E=1e6/nu=0.3 vs E=3e6/nu=0.45
    const double e_star = 1.0 / ((1 - 0.09) / 1.0e6 + (1 - 0.2025) / 3.0e6);
    CHECK_CLOSE(m.e_eff, e_star, 1e-14);
    // scaling: F(4 delta) = 8 F(delta), F(lambda R) = sqrt(lambda) F(R)
    CHECK_CLOSE(HertzLaw::force(m, r_eff, 4 * delta), 8.0 * HertzLaw::force(m, r_eff, delta),
                1e-14);
    CHECK_CLOSE(HertzLaw::force(m, 9 * r_eff, delta), 3.0 * HertzLaw::force(m, r_eff, delta),
                1e-14);
    CHECK(HertzLaw::force(m, r_eff, 0.0) == 0.0);
}

TEST(hooke_analytic_value) {
    const HookeLaw law{2.5e4};
    const PairMaterial m = some_material();
    CHECK_CLOSE(law.force(m, 1.0, 3e-4), 2.5e4 * 3e-4, 1e-15);
    CHECK_CLOSE(law.energy(m, 1.0, 3e-4), 0.5 * 2.5e4 * 9e-8, 1e-15);
    CHECK(law.stiffness(m, 1.0, 1e-3) == 2.5e4);
    CHECK_CLOSE(law.tangential_stiffness(m, 1.0, 1e-3, 2.0 / 7.0), 2.5e4 * 2.0 / 7.0, 1e-15);
}

template <class Law>
void check_derivatives(const Law& law) {
    const PairMaterial m = some_material();
    for (double r_eff : {1e-3, 0.01, 0.3}) {
        for (double frac : {1e-4, 1e-3, 0.01, 0.1}) {
            const double delta = frac * r_eff, h = 1e-5 * delta;
            // central differences: error O(h^2) ~ 1e-10 relative
            const double dU =
                (law.energy(m, r_eff, delta + h) - law.energy(m, r_eff, delta - h)) / (2 * h);
            const double dF =
                (law.force(m, r_eff, delta + h) - law.force(m, r_eff, delta - h)) / (2 * h);
            CHECK_CLOSE(dU, law.force(m, r_eff, delta), 1e-7);
            CHECK_CLOSE(dF, law.stiffness(m, r_eff, delta), 1e-7);
        }
    }
}

TEST(hertz_force_is_energy_derivative) { check_derivatives(HertzLaw{}); }
TEST(hooke_force_is_energy_derivative) { check_derivatives(HookeLaw{1.7e5}); }

TEST(normal_law_registry_dispatch) {
    CHECK(kNumNormalLaws == 2);
    CHECK(std::string(kNormalLawNames[static_cast<int>(NormalLawKind::hooke)]) == "hooke");
    CHECK(std::string(kNormalLawNames[static_cast<int>(NormalLawKind::hertz)]) == "hertz");
    const PairMaterial m = some_material();
    ContactModelParams p;
    p.normal = NormalLawKind::hooke;
    p.hooke_stiffness = 2.5e4;
    auto force = [&](const auto& law) { return law.force(m, 0.01, 1e-4); };
    CHECK(with_normal_law(p, force) == HookeLaw{2.5e4}.force(m, 0.01, 1e-4));
    p.normal = NormalLawKind::hertz;
    CHECK(with_normal_law(p, force) == HertzLaw::force(m, 0.01, 1e-4));
}

TEST(mindlin_tangential_stiffness) {
    const Material a{1.0e6, 0.3, 1000.0};
    const PairMaterial m = mix(a, a);
    const double g = a.youngs_modulus / (2 * 1.3);
    CHECK_CLOSE(m.g_eff, 1.0 / (2 * (2 - 0.3) / g), 1e-14);
    CHECK_CLOSE(HertzLaw::tangential_stiffness(m, 0.01, 1e-4, 0.0), 8.0 * m.g_eff * std::sqrt(1e-6),
                1e-14);
    // rigid partner: E* = E/(1-nu^2)
    CHECK_CLOSE(mix_rigid(a).e_eff, 1.0e6 / 0.91, 1e-14);
}

// ---------------------------------------------------------------- damping maps ---------

TEST(restitution_maps_are_inverse) {
    for (int k = 0; k < kNumNormalLaws; ++k) {  // every registered law
        const NormalLawKind law = static_cast<NormalLawKind>(k);
        CHECK(damping_ratio_from_restitution(law, 1.0) == 0.0);
        CHECK(restitution_from_damping_ratio(law, 0.0) == 1.0);
        double last = 0.0;
        for (double e : {0.05, 0.3, 0.6, 0.9, 0.99}) {
            const double z = damping_ratio_from_restitution(law, e);
            CHECK(z > 0.0);
            if (e > 0.05) CHECK(z < last);  // monotone: more restitution, less damping
            last = z;
            CHECK_CLOSE(restitution_from_damping_ratio(law, z), e, 1e-9);
        }
        bool threw = false;
        try {
            damping_ratio_from_restitution(law, 1.5);
        } catch (const InputError&) {
            threw = true;
        }
        CHECK(threw);
        threw = false;
        try {
            damping_ratio_from_restitution(law, 0.0);
        } catch (const InputError&) {
            threw = true;
        }
        CHECK(threw);
    }
}

TEST(hooke_damping_closed_form) {
    for (double e : {0.1, 0.5, 0.8}) {
        const double le = std::log(e);
        CHECK_CLOSE(damping_ratio_from_restitution(NormalLawKind::hooke, e),
                    2.0 * -le / std::sqrt(le * le + M_PI * M_PI), 1e-14);
    }
    // independent check: integrate the damped linear oscillator
    const HookeLaw law{1.0e4};
    const PairMaterial m = some_material();
    for (double e : {0.3, 0.9}) {
        const double z = damping_ratio_from_restitution(NormalLawKind::hooke, e);
        CHECK_CLOSE(
            measured_restitution(law, m, 0.01, 0.02, z, 0.5, M_PI * std::sqrt(0.02 / 1.0e4)), e,
            1e-6);
    }
}

TEST(hertz_damping_exact_restitution) {
    // the map must be exact for the real (unclipped) damped Hertz collision, independent of
    // v0, m*, R*, E* — checked with a different integrator at two impact speeds
    const PairMaterial m = some_material();
    for (double e : {0.3, 0.6, 0.9}) {
        const double z = damping_ratio_from_restitution(NormalLawKind::hertz, e);
        for (double v0 : {0.1, 2.0}) {
            const double tc = 2.868 * std::pow(1e-6 / (0.005 * m.e_eff * m.e_eff * v0), 0.2);
            CHECK_CLOSE(measured_restitution(HertzLaw{}, m, 0.005, 1e-3, z, v0, tc), e, 1e-6);
        }
    }
}

// ---------------------------------------------------------------- tangential -----------

TEST(coulomb_cap_and_spring_reset) {
    const Vec3 n = random_unit();
    const Vec3 t = (Vec3::UnitX() - Vec3::UnitX().dot(n) * n).normalized();
    const double k_t = 1.0e4, c_t = 3.0, mu = 0.4, fn = 2.0, dt = 1e-5;
    // sticking: small displacement -> elastic force, not sliding
    {
        Vec3 xi = 1e-6 * t;
        const Vec3 vt = 1e-3 * t;
        const TangentialResult r = tangential_force(xi, n, vt, k_t, c_t, mu, fn, dt);
        CHECK(!r.sliding);
        const Vec3 expect = -k_t * (1e-6 * t + vt * dt) - c_t * vt;
        CHECK_CLOSE((r.force - expect).norm() + 1.0, 1.0, 1e-14);
        CHECK(r.force.norm() <= mu * fn);
    }
    // sliding: large displacement -> |F_t| = mu |F_n| exactly, spring reset consistent
    {
        Vec3 xi = 1e-2 * t;
        const Vec3 vt = 0.2 * t;
        const TangentialResult r = tangential_force(xi, n, vt, k_t, c_t, mu, fn, dt);
        CHECK(r.sliding);
        CHECK_CLOSE(r.force.norm(), mu * fn, 1e-13);
        CHECK(r.force.dot(t) < 0.0);  // opposes the slip
        CHECK_CLOSE((-k_t * xi - c_t * vt - r.force).norm() + 1.0, 1.0, 1e-12);
        // next step with no slip: the spring holds exactly at the cap (no jump)
        Vec3 xi2 = xi;
        const TangentialResult r2 = tangential_force(xi2, n, Vec3::Zero(), k_t, c_t, mu, fn, dt);
        CHECK(r2.force.norm() <= mu * fn * (1 + 1e-12));
    }
    // random cases: the cap always holds
    for (int s = 0; s < 200; ++s) {
        const Vec3 nn = random_unit();
        Vec3 xi = uniform(0, 1e-3) * random_unit();
        Vec3 vt = uniform(0, 1.0) * random_unit();
        vt -= vt.dot(nn) * nn;
        const double f = uniform(0.0, 5.0), m = uniform(0.0, 1.0);
        const TangentialResult r = tangential_force(xi, nn, vt, k_t, c_t, m, f, dt);
        CHECK(r.force.norm() <= m * f * (1 + 1e-12) + 1e-300);
        CHECK(std::abs(r.force.dot(nn)) <= 1e-12 * (1e-300 + r.force.norm()) + 1e-18);
    }
}

TEST(history_rotation_keeps_length) {
    for (int s = 0; s < 100; ++s) {
        const Vec3 n = random_unit();
        Vec3 xi = uniform(1e-6, 1e-3) * random_unit();  // generic: has a normal component
        const double len = xi.norm();
        // no slip, huge cap: only the rotation acts
        tangential_force(xi, n, Vec3::Zero(), 1.0, 0.0, 1e30, 1.0, 1e-5);
        CHECK_CLOSE(xi.norm(), len, 1e-13);
        CHECK(std::abs(xi.dot(n)) <= 1e-12 * len);
    }
}

// ---------------------------------------------------------------- composed kernel ------

TEST(contact_kernel_newton_third_law) {
    const PairMaterial m = some_material();
    for (int s = 0; s < 50; ++s) {
        ContactState a;
        a.n = random_unit();
        a.delta = uniform(1e-6, 1e-4);
        a.v_rel = uniform(0, 0.5) * random_unit();
        a.r_eff = 0.005;
        a.m_eff = 1e-3;
        a.mat = m;
        ContactState b = a;  // the same contact seen from j
        b.n = -a.n;
        b.v_rel = -a.v_rel;
        Vec3 xa = 1e-7 * random_unit();
        xa -= xa.dot(a.n) * a.n;
        Vec3 xb = -xa;
        const double zeta = damping_ratio_from_restitution(NormalLawKind::hertz, 0.7);
        const ContactResult ra =
            contact_force<HertzLaw, true>(HertzLaw{}, a, zeta, 0.3, 0.0, 1.0, &xa, 1e-6);
        const ContactResult rb =
            contact_force<HertzLaw, true>(HertzLaw{}, b, zeta, 0.3, 0.0, 1.0, &xb, 1e-6);
        CHECK((ra.force + rb.force).norm() <= 1e-13 * ra.force.norm());
        CHECK((xa + xb).norm() <= 1e-13 * xa.norm());
        CHECK_CLOSE(ra.fn, rb.fn, 1e-14);
    }
}

// ---------------------------------------------------------------- Boussinesq -----------

// Two contacts on a sphere of radius R at angle theta: the kernel must equal
//   delta_{k->c} E R / (gamma F) = -(1+nu) B / (4 pi s),  B = 2-2nu+2(1-2nu)s-(7-8nu)s^2.
double sphere_closed_form(double theta, double nu) {
    const double s = std::sin(0.5 * theta);
    const double B = 2 - 2 * nu + 2 * (1 - 2 * nu) * s - (7 - 8 * nu) * s * s;
    return -(1 + nu) * B / (4 * M_PI * s);
}

double kernel_on_sphere(double theta, double nu, const Mat3& rot, double R, double E, double gamma,
                        const Vec3& centre) {
    const Vec3 pk = rot * Vec3::UnitZ();  // outward directions of the contact points
    const Vec3 pc = rot * Vec3(std::sin(theta), 0.0, std::cos(theta));
    // normals point INTO the particle; points on the surface; patch radius a_k = 0
    const double k =
        boussinesq_influence(-pk, -pc, centre + R * pk, centre + R * pc, 0.0, E, nu, gamma);
    return k * E * R / gamma;
}

TEST(boussinesq_sphere_table) {
    const Mat3 I = Mat3::Identity();
    CHECK_NEAR(kernel_on_sphere(M_PI, 0.3, I, 1.0, 1.0, 1.0, Vec3::Zero()), 0.2483, 5e-5);
    CHECK_NEAR(kernel_on_sphere(M_PI, 0.5, I, 1.0, 1.0, 1.0, Vec3::Zero()), 0.2387, 5e-5);
    CHECK_NEAR(kernel_on_sphere(M_PI / 6, 0.3, I, 1.0, 1.0, 1.0, Vec3::Zero()), -0.5192, 5e-5);
    CHECK_NEAR(kernel_on_sphere(M_PI / 6, 0.5, I, 1.0, 1.0, 1.0, Vec3::Zero()), -0.3685, 5e-5);
    // sign change near 70.5 deg at nu = 0.5 (B = 0 at s = 1/3)
    CHECK(kernel_on_sphere(70.0 * M_PI / 180, 0.5, I, 1, 1, 1, Vec3::Zero()) < 0.0);
    CHECK(kernel_on_sphere(71.0 * M_PI / 180, 0.5, I, 1, 1, 1, Vec3::Zero()) > 0.0);
}

TEST(boussinesq_sphere_closed_form_random_frames) {
    for (int s = 0; s < 300; ++s) {
        const double theta = uniform(0.05, M_PI);
        const double nu = (s % 5 == 0) ? 0.5 : uniform(0.0, 0.5);
        const double R = uniform(1e-3, 1.0), E = uniform(1e3, 1e9), gamma = uniform(0.5, 1.5);
        const Vec3 centre(uniform(-1, 1), uniform(-1, 1), uniform(-1, 1));
        const double got = kernel_on_sphere(theta, nu, random_rotation(), R, E, gamma, centre);
        CHECK_CLOSE(got, sphere_closed_form(theta, nu), 1e-12);
    }
    // symmetric in k <-> c on a sphere
    const Mat3 rot = random_rotation();
    const Vec3 pk = rot * Vec3::UnitZ(), pc = rot * Vec3(std::sin(1.0), 0, std::cos(1.0));
    const double kc = boussinesq_influence(-pk, -pc, pk, pc, 0.0, 1.0, 0.3, 1.0);
    const double ck = boussinesq_influence(-pc, -pk, pc, pk, 0.0, 1.0, 0.3, 1.0);
    CHECK_CLOSE(kc, ck, 1e-13);
}

TEST(boussinesq_degenerate_geometry) {
    const Vec3 n = Vec3::UnitZ();
    // coincident points, zero patch radius: no contribution, finite
    CHECK(boussinesq_influence(n, n, Vec3::Zero(), Vec3::Zero(), 0.0, 1.0, 0.3, 1.0) == 0.0);
    // coincident points with a patch: finite, equals the value at d = a_k
    const double v = boussinesq_influence(n, n, Vec3::Zero(), Vec3::Zero(), 1e-3, 1.0, 0.3, 1.0);
    CHECK(std::isfinite(v));
    // 1/d scaling for coplanar points (half-space: n_k = n_c, u in plane): bracket = 2(1-nu)
    const double v1 =
        boussinesq_influence(n, n, Vec3::Zero(), Vec3(1e-2, 0, 0), 0.0, 2.0, 0.3, 1.0);
    CHECK_CLOSE(v1, -(1.3) / (2 * M_PI * 2.0 * 1e-2) * 2 * (1 - 0.3), 1e-13);
    // denominator floor: c "behind" k (n_k . u = -1) stays finite
    CHECK(std::isfinite(
        boussinesq_influence(n, n, Vec3::Zero(), Vec3(0, 0, -1e-2), 0.0, 1.0, 0.3, 1.0)));
}

// The conservative closure's interpolant of a patch table (PatchKernelTable::coupling_smooth):
// it passes through the grid values (where bilinear coupling_at does too), its derivatives are
// those of its own values (central differences), and dG/dcos stays finite at theta = pi.
TEST(patch_table_smooth_interpolant) {
    PatchKernelTable T;
    T.n_theta = 181;
    T.n_alpha = 29;
    T.dtheta = M_PI / 180.0;
    T.dalpha = 0.025;
    T.coupling.resize(T.n_theta * T.n_alpha);
    T.self_reg.assign(T.n_alpha, 0.1);
    for (int i = 0; i < T.n_theta; ++i)
        for (int j = 0; j < T.n_alpha; ++j) {
            const double th = i * T.dtheta, a = j * T.dalpha;  // smooth, even in theta - pi
            T.coupling[i * T.n_alpha + j] = (0.1 + 0.05 * std::cos(th)) * (1.0 - 0.3 * a * a);
        }
    double gc, ga;
    for (int i : {10, 45, 90, 133, 179})
        for (int j : {0, 3, 12, 27}) {
            const double c = std::cos(i * T.dtheta), a = j * T.dalpha;
            if (i * T.dtheta < a) continue;  // theta held at alpha: not a grid node
            CHECK_CLOSE(T.coupling_smooth(c, a, gc, ga), T.coupling_at(c, a), 1e-12);
        }
    for (double th : {0.3, 1.0, 1.9, 2.7, 3.1})
        for (double a : {0.01, 0.13, 0.41}) {
            const double c = std::cos(th), h = 1e-6;
            T.coupling_smooth(c, a, gc, ga);
            double d1, d2;
            const double fc =
                (T.coupling_smooth(c + h, a, d1, d2) - T.coupling_smooth(c - h, a, d1, d2)) /
                (2 * h);
            const double fa =
                (T.coupling_smooth(c, a + h, d1, d2) - T.coupling_smooth(c, a - h, d1, d2)) /
                (2 * h);
            CHECK_CLOSE(gc, fc, 1e-5);
            CHECK_CLOSE(ga, fa, 1e-5);
            if (th > a)  // the function's own slope (held theta: none)
                CHECK_CLOSE(gc, 0.05 * (1.0 - 0.3 * a * a), 2e-3);
            else CHECK(gc == 0.0);
        }
    T.coupling_smooth(-1.0, 0.2, gc, ga);
    CHECK(std::isfinite(gc) && std::abs(gc) < 1.0);
    // I(alpha) = int_0^alpha x^5 S dx: S = 0.1 + c_log ln x in closed form
    T.c_log = -0.02;
    T.prepare();
    const double a = 0.3;
    const double want =
        0.1 * std::pow(a, 6) / 6 + T.c_log * std::pow(a, 6) * (std::log(a) / 6 - 1.0 / 36);
    CHECK_CLOSE(T.self_integral(a), want, 1e-9);
    for (int i = 1; i < 12; ++i) {  // a non-constant self_reg: the prefix sums against quadrature
        T.self_reg[i] = 0.1 + 0.01 * i * i;
    }
    T.prepare();
    for (double x : {0.013, 0.2, 0.4499, 0.71, 0.9}) {
        double q = 0.0;
        const int nq = 200000;
        for (int k = 0; k < nq; ++k) {  // midpoint rule on x^5 S(x)
            const double y = (k + 0.5) * x / nq;
            q += std::pow(y, 5) * T.self_at(y) * x / nq;
        }
        CHECK_CLOSE(T.self_integral(x), q, 1e-6);
    }
}

int main() { return mcdem_test::run_all(); }
