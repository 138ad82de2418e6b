// C++ engine tests: box kinematics (minimum image, Lees–Edwards wrap), the neighbour list
// against brute force, Newton's third law and angular momentum of a real pair, frame
// invariance of a frictional contact with history under random rotations, and
// thread-count determinism (bit-identical raw bytes).
#include "check.hpp"

#include "mcdem/neighbor.hpp"
#include "mcdem/parallel.hpp"
#include "mcdem/simulation.hpp"

#include <algorithm>
#include <cstring>
#include <random>
#include <set>

using namespace mcdem;

namespace {

std::mt19937_64 gen(7771);
double uniform(double a, double b) { return std::uniform_real_distribution<double>(a, b)(gen); }
Mat3 random_rotation() {
    std::normal_distribution<double> n(0.0, 1.0);
    Eigen::Quaterniond q(n(gen), n(gen), n(gen), n(gen));
    q.normalize();
    return q.toRotationMatrix();
}

Box make_box(Vec3 lo, Vec3 hi, bool px, bool py, bool pz, double shear = 0.0, double offset = 0.0) {
    Box b;
    b.lower = lo;
    b.upper = hi;
    b.periodic[0] = px;
    b.periodic[1] = py;
    b.periodic[2] = pz;
    b.shear_rate = shear;
    b.shear_offset = offset;
    return b;
}

// Is there an image of j within rc of i? Images of j: x_j + ky offset + kx Lx, y_j + ky Ly,
// z_j + kz Lz (open axes: k = 0 only).
bool brute_contact(const Box& b, const Vec3& xi, const Vec3& xj, double rc) {
    const Vec3 L = b.length();
    const int kx = b.periodic[0] ? 2 : 0, ky = b.periodic[1] ? 1 : 0, kz = b.periodic[2] ? 1 : 0;
    for (int a = -kx; a <= kx; ++a)
        for (int c = -ky; c <= ky; ++c)
            for (int e = -kz; e <= kz; ++e) {
                Vec3 img = xj + Vec3(a * L[0] + c * b.shear_offset, c * L[1], e * L[2]);
                if ((xi - img).squaredNorm() < rc * rc) return true;
            }
    return false;
}

// Checks the neighbour list of random particles in `box` against brute force.
void check_neighbors(const Box& box, Index n, double r0, double poly, double skin) {
    Particles p;
    p.resize(n);
    const Vec3 L = box.length();
    for (Index k = 0; k < n; ++k) {
        for (int a = 0; a < 3; ++a) {
            // open axes: let particles stray outside the nominal box
            const double ext = box.periodic[a] ? 0.0 : 0.3 * L[a];
            p.x[3 * k + a] = uniform(box.lower[a] - ext, box.upper[a] + ext);
            if (box.periodic[a] && p.x[3 * k + a] >= box.upper[a]) p.x[3 * k + a] = box.lower[a];
        }
        p.radius[k] = r0 * uniform(1.0 - poly, 1.0 + poly);
    }
    NeighborList nl;
    nl.skin = skin;
    nl.build(p, box, {});
    std::set<std::pair<Index, Index>> listed, brute;
    for (Index i = 0; i < n; ++i) {
        for (Index q = nl.offsets[i]; q < nl.offsets[i + 1]; ++q) {
            CHECK(nl.i[q] == i);
            CHECK(nl.j[q] > i);
            if (q > nl.offsets[i]) CHECK(nl.j[q] > nl.j[q - 1]);  // sorted rows, no duplicates
            listed.insert({i, nl.j[q]});
        }
        for (Index j = i + 1; j < n; ++j)
            if (brute_contact(box, row3(p.x.data(), i), row3(p.x.data(), j),
                              p.radius[i] + p.radius[j] + skin))
                brute.insert({i, j});
    }
    CHECK(listed == brute);
    CHECK(!brute.empty());
    if (listed != brute)
        std::fprintf(stderr, "    listed %zu, brute %zu pairs\n", listed.size(), brute.size());
    // transpose: each pair appears exactly once in its j's column
    std::vector<int> seen(nl.n_pairs(), 0);
    for (Index k = 0; k < n; ++k)
        for (Index s = nl.t_offsets[k]; s < nl.t_offsets[k + 1]; ++s) {
            CHECK(nl.j[nl.t_pairs[s]] == k);
            ++seen[nl.t_pairs[s]];
        }
    CHECK(std::all_of(seen.begin(), seen.end(), [](int c) { return c == 1; }));
}

ContactModelParams frictional_hertz(double e, double mu) {
    ContactModelParams m;
    m.normal = NormalLawKind::hertz;
    m.restitution = e;
    m.friction = mu;
    return m;
}

bool same_bytes(const std::vector<double>& a, const std::vector<double>& b) {
    return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

}  // namespace

// ---------------------------------------------------------------- box ------------------

TEST(minimum_image_periodic) {
    const Box b = make_box(Vec3(-1, 0, 2), Vec3(2, 4, 7), true, true, true);
    const Vec3 L = b.length();
    for (int s = 0; s < 1000; ++s) {
        const Vec3 d0(uniform(-1.4 * L[0], 1.4 * L[0]), uniform(-1.4 * L[1], 1.4 * L[1]),
                      uniform(-1.4 * L[2], 1.4 * L[2]));
        Vec3 d = d0;
        b.minimum_image(d);
        for (int a = 0; a < 3; ++a) {
            CHECK(std::abs(d[a]) <= 0.5 * L[a] * (1 + 1e-14));
            const double k = (d0[a] - d[a]) / L[a];  // an integer number of periods
            CHECK_NEAR(k, std::round(k), 1e-12);
        }
    }
    // open axes untouched
    const Box o = make_box(Vec3(0, 0, 0), Vec3(1, 1, 1), false, true, false);
    Vec3 d(5.0, 0.7, -3.0);
    o.minimum_image(d);
    CHECK(d[0] == 5.0 && d[2] == -3.0);
    CHECK_NEAR(d[1], -0.3, 1e-15);
}

TEST(lees_edwards_minimum_image_and_wrap) {
    const double gdot = 3.0;
    Box b = make_box(Vec3(0, 0, 0), Vec3(2, 3, 1.5), true, true, true, gdot, 0.0);
    // offset advance: gdot Ly t mod Lx
    for (int s = 0; s < 1000; ++s) b.advance(1e-3);
    CHECK_NEAR(b.shear_offset, std::fmod(gdot * 3.0 * 1.0, 2.0), 1e-12);
    for (int s = 0; s < 500; ++s) {
        b.shear_offset = uniform(0.0, 2.0);
        const Vec3 L = b.length();
        // minimum image: d' = d - ky (offset, Ly, 0) - kx Lx ex - kz Lz ez,
        //                dv' = dv - ky gdot Ly ex
        const Vec3 d0(uniform(-3, 3), uniform(-4, 4), uniform(-2, 2)),
            dv0(uniform(-1, 1), uniform(-1, 1), uniform(-1, 1));
        Vec3 d = d0, dv = dv0;
        b.minimum_image(d, dv);
        const double ky = std::round((d0[1] - d[1]) / L[1]);
        CHECK_NEAR((d0[1] - d[1]) / L[1], ky, 1e-12);
        const double kx = (d0[0] - d[0] - ky * b.shear_offset) / L[0];
        CHECK_NEAR(kx, std::round(kx), 1e-12);
        CHECK_NEAR(dv0[0] - dv[0], ky * gdot * L[1], 1e-12);
        CHECK(dv[1] == dv0[1] && dv[2] == dv0[2]);
        for (int a = 0; a < 3; ++a) CHECK(std::abs(d[a]) <= 0.5 * L[a] * (1 + 1e-14));

        // wrap: a particle leaving through y_hi (or y_lo) re-enters shifted by the offset with
        // v_x reduced (increased) by gdot Ly; the pair geometry with any other particle,
        // positions AND relative velocities, is unchanged by the wrap
        Vec3 x(uniform(0, 2), uniform(-0.5, 3.5), uniform(0, 1.5)),
            v(uniform(-1, 1), uniform(-1, 1), uniform(-1, 1));
        const Vec3 x_old = x, v_old = v;
        b.wrap(x.data(), v.data());
        for (int a = 0; a < 3; ++a) CHECK(x[a] >= b.lower[a] && x[a] < b.upper[a]);
        const double cy = std::round((x_old[1] - x[1]) / L[1]);
        CHECK_NEAR(v_old[0] - v[0], cy * gdot * L[1], 1e-12);
        const double cx = (x_old[0] - x[0] - cy * b.shear_offset) / L[0];
        CHECK_NEAR(cx, std::round(cx), 1e-12);
        const Vec3 xo(uniform(0, 2), uniform(0, 3), uniform(0, 1.5)),
            vo(uniform(-1, 1), uniform(-1, 1), uniform(-1, 1));
        Vec3 d1 = x_old - xo, dv1 = v_old - vo, d2 = x - xo, dv2 = v - vo;
        b.minimum_image(d1, dv1);
        b.minimum_image(d2, dv2);
        CHECK((d1 - d2).norm() < 1e-12);
        CHECK((dv1 - dv2).norm() < 1e-12);
    }
}

// ---------------------------------------------------------------- neighbour list -------

TEST(neighbor_list_open) {
    check_neighbors(make_box(Vec3(0, 0, 0), Vec3(1, 1, 1), false, false, false), 400, 0.03, 0.0,
                    0.01);
}
TEST(neighbor_list_open_polydisperse) {
    check_neighbors(make_box(Vec3(0, 0, 0), Vec3(1, 2, 1), false, false, false), 500, 0.03, 0.6,
                    0.005);
}
TEST(neighbor_list_periodic) {
    check_neighbors(make_box(Vec3(-1, 0, 0), Vec3(0, 1, 1), true, true, true), 500, 0.035, 0.3,
                    0.01);
}
TEST(neighbor_list_mixed_periodicity) {
    check_neighbors(make_box(Vec3(0, 0, 0), Vec3(1, 1, 1), true, false, true), 400, 0.04, 0.2,
                    0.01);
}
TEST(neighbor_list_small_periodic_two_cells) {
    // L = 2.1 r_cut: 2 cells per axis, neighbour cells wrap onto each other
    for (int s = 0; s < 5; ++s)
        check_neighbors(make_box(Vec3(0, 0, 0), Vec3(0.21, 0.21, 0.21), true, true, true), 60,
                        0.022, 0.1, 0.005);
}
TEST(neighbor_list_small_periodic_three_cells) {
    for (int s = 0; s < 5; ++s)
        check_neighbors(make_box(Vec3(0, 0, 0), Vec3(0.33, 0.25, 0.4), true, true, true), 80, 0.023,
                        0.1, 0.002);
}
TEST(neighbor_list_lees_edwards_offsets) {
    for (double off : {0.0, 1e-9, 0.123, 0.5, 0.77, 0.9999999}) {
        check_neighbors(make_box(Vec3(0, 0, 0), Vec3(1, 1, 1), true, true, true, 0.7, off), 500,
                        0.03, 0.3, 0.01);
        check_neighbors(
            make_box(Vec3(0, 0, 0), Vec3(0.25, 0.23, 0.3), true, true, true, -2.0, off * 0.25), 60,
            0.025, 0.1, 0.005);
    }
}
TEST(neighbor_list_too_small_box_is_an_error) {
    Particles p;
    p.resize(2);
    p.radius[0] = p.radius[1] = 0.1;
    NeighborList nl;
    nl.skin = 0.01;
    bool threw = false;
    try {
        nl.build(p, make_box(Vec3(0, 0, 0), Vec3(0.3, 1, 1), true, true, true), {});
    } catch (const InputError&) {
        threw = true;
    }
    CHECK(threw);
}

// ---------------------------------------------------------------- pair forces ----------

namespace {
struct PairRun {
    std::vector<double> f, t, hist;
    Vec3 x0;
};
// Two frictional spheres in an open box, obliquely colliding with spin; positions, velocities
// and spins mapped by the rotation `rot` about `centre`. Returns state after `steps` steps.
PairRun run_pair(const Mat3& rot, const Vec3& centre, int steps) {
    Box b = make_box(Vec3(-1, -1, -1), Vec3(1, 1, 1), false, false, false);
    Simulation sim(b, frictional_hertz(0.6, 0.4), MultiContactParams{}, 2e-6);
    sim.add_material(Material{1.0e6, 0.3, 1000.0});
    const double r = 0.01;
    const Vec3 x_a(0.0, 0.0, 0.0), x_b = Vec3(0.0178, 0.0007, -0.0003);
    const Vec3 v_a(0.3, 0.05, -0.02), v_b(-0.2, -0.1, 0.08);
    const Vec3 w_a(5.0, -3.0, 8.0), w_b(-2.0, 6.0, 1.0);
    double x[6], v[6], w[6];
    const Vec3 xs[2] = {x_a, x_b}, vs[2] = {v_a, v_b}, ws[2] = {w_a, w_b};
    for (int k = 0; k < 2; ++k) {
        const Vec3 xr = centre + rot * xs[k], vr = rot * vs[k], wr = rot * ws[k];
        for (int a = 0; a < 3; ++a) {
            x[3 * k + a] = xr[a];
            v[3 * k + a] = vr[a];
            w[3 * k + a] = wr[a];
        }
    }
    const double rad[2] = {r, 0.8 * r};
    sim.set_skin(0.002);
    sim.add_particles(2, x, rad, v, w, nullptr, 0, nullptr);
    sim.run(steps);
    PairRun out;
    out.f = sim.particles().f;
    out.t = sim.particles().torque;
    out.hist = sim.pair_history();
    out.x0 = row3(sim.particles().x.data(), 0);
    return out;
}
}  // namespace

TEST(pair_newton_third_law_and_angular_momentum) {
    Box b = make_box(Vec3(-1, -1, -1), Vec3(1, 1, 1), false, false, false);
    Simulation sim(b, frictional_hertz(0.5, 0.5), MultiContactParams{}, 2e-6);
    sim.add_material(Material{1.0e6, 0.3, 1000.0});
    sim.add_material(Material{3.0e6, 0.45, 2000.0});
    const double x[6] = {0, 0, 0, 0.018, 0.004, 0.001}, v[6] = {0.1, 0, 0, -0.1, 0.2, 0};
    const double w[6] = {10, 0, 3, 0, -4, 2};
    const double r1 = 0.01, r2 = 0.009;
    sim.add_particles(1, x, &r1, v, w, nullptr, 0, nullptr);
    sim.add_particles(1, x + 3, &r2, v + 3, w + 3, nullptr, 1, nullptr);
    for (int s = 0; s < 20; ++s) {
        sim.run(5);
        const Particles& p = sim.particles();
        const Vec3 f0 = row3(p.f.data(), 0), f1 = row3(p.f.data(), 1);
        CHECK(f0.norm() > 0.0);
        CHECK((f0 + f1).norm() == 0.0);  // exact: j receives the negated pair force
        const Vec3 t0 = row3(p.torque.data(), 0), t1 = row3(p.torque.data(), 1);
        const Vec3 l = row3(p.x.data(), 0).cross(f0) + row3(p.x.data(), 1).cross(f1) + t0 + t1;
        CHECK(l.norm() <= 1e-12 * (f0.norm() * 0.02 + t0.norm()));
    }
}

TEST(pair_frame_invariance_with_history) {
    const int steps = 150;  // through loading, sticking/sliding, with an evolving history
    const PairRun ref = run_pair(Mat3::Identity(), Vec3::Zero(), steps);
    CHECK(Eigen::Map<const Vec3>(ref.hist.data()).norm() > 0.0);
    for (int s = 0; s < 5; ++s) {
        const Mat3 R = random_rotation();
        const Vec3 c(uniform(-0.3, 0.3), uniform(-0.3, 0.3), uniform(-0.3, 0.3));
        const PairRun rr = run_pair(R, c, steps);
        CHECK(rr.hist.size() == 3);
        for (int k = 0; k < 2; ++k) {
            const Vec3 f = R * Eigen::Map<const Vec3>(ref.f.data() + 3 * k);
            const Vec3 t = R * Eigen::Map<const Vec3>(ref.t.data() + 3 * k);
            CHECK((Eigen::Map<const Vec3>(rr.f.data() + 3 * k) - f).norm() <= 1e-8 * f.norm());
            CHECK((Eigen::Map<const Vec3>(rr.t.data() + 3 * k) - t).norm() <= 1e-8 * t.norm());
        }
        const Vec3 h = R * Eigen::Map<const Vec3>(ref.hist.data());
        CHECK((Eigen::Map<const Vec3>(rr.hist.data()) - h).norm() <= 1e-8 * h.norm());
        CHECK((rr.x0 - (c + R * ref.x0)).norm() <= 1e-12);
    }
}

// ---------------------------------------------------------------- determinism ----------

namespace {
struct Snapshot {
    std::vector<double> x, v, w, f, t, hist;
    std::int64_t builds;
    int team;  // OpenMP team of the last gather (Diagnostics::threads)
};
// n particles on the first n sites of an m^3 lattice (m the least with m^3 >= n) in a
// periodic box, frictional Hertz, random velocities and spins.
Snapshot run_dense_box(int threads, Index n, int steps) {
    parallel::set_num_threads(threads);
    CHECK(parallel::max_threads() == threads);
    std::mt19937_64 g(42);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    int m = 1;
    while (static_cast<Index>(m) * m * m < n) ++m;
    const double a = 0.019;
    Box b = make_box(Vec3(0, 0, 0), Vec3(m * a, m * a, m * a), true, true, true, 2.0, 0.0);
    Simulation sim(b, frictional_hertz(0.5, 0.5), MultiContactParams{}, 1e-4);
    sim.add_material(Material{1.0e6, 0.3, 1000.0});
    std::vector<double> x(3 * n), v(3 * n), w(3 * n), r(n);
    for (Index k = 0; k < n; ++k) {
        const int ix = k % m, iy = (k / m) % m, iz = k / (m * m);
        const double c[3] = {(ix + 0.5) * a, (iy + 0.5) * a, (iz + 0.5) * a};
        for (int d = 0; d < 3; ++d) {
            x[3 * k + d] = c[d] + 0.02 * a * u(g);
            v[3 * k + d] = 0.2 * u(g);
            w[3 * k + d] = 20.0 * u(g);
        }
        r[k] = 0.5 * a * (1.02 + 0.02 * u(g));
    }
    sim.set_skin(3e-4);
    sim.add_particles(n, x.data(), r.data(), v.data(), w.data(), nullptr, 0, nullptr);
    sim.run(steps);
    const Particles& p = sim.particles();
    return {p.x,
            p.v,
            p.omega,
            p.f,
            p.torque,
            sim.pair_history(),
            sim.neighbors().n_builds,
            sim.diagnostics().threads};
}

// 1 vs 2 threads on n particles: the team sizes the engine reports, then every state array
// and the contact history byte for byte.
void check_one_vs_two_threads(Index n, int steps, int expected_team) {
    const int old = parallel::max_threads();
    const Snapshot a = run_dense_box(1, n, steps), b = run_dense_box(2, n, steps);
    parallel::set_num_threads(old);
    CHECK(a.team == 1);
    CHECK(b.team == expected_team);  // the path the test is about really ran
    CHECK(a.builds > 1);             // the run crossed neighbour-list rebuilds
    CHECK(a.builds == b.builds);
    CHECK(same_bytes(a.x, b.x));
    CHECK(same_bytes(a.v, b.v));
    CHECK(same_bytes(a.w, b.w));
    CHECK(same_bytes(a.f, b.f));
    CHECK(same_bytes(a.t, b.t));
    CHECK(same_bytes(a.hist, b.hist));
    std::fprintf(stderr, "    determinism n = %lld: team %d, %lld neighbour builds, %zu pairs\n",
                 static_cast<long long>(n), b.team, static_cast<long long>(a.builds),
                 a.hist.size() / 3);
}
}  // namespace

// 16^3 = 4096 particles: twice parallel::kParallelMin, so every particle loop of the step
// runs on the 2-thread team (asserted through Diagnostics::threads).
TEST(determinism_one_vs_two_threads) { check_one_vs_two_threads(4096, 40, 2); }

// The threshold itself: one particle below it the step runs serially even on 2 threads,
// at it the 2-thread team runs and the result is still bit-identical.
TEST(determinism_parallel_threshold) {
    const Index n0 = static_cast<Index>(parallel::kParallelMin);
    const Snapshot below = run_dense_box(2, n0 - 1, 5);
    CHECK(below.team == 1);
    check_one_vs_two_threads(n0, 40, 2);
}

int main() { return mcdem_test::run_all(); }
