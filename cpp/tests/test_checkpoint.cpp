// C++ checkpoint tests (checkpoint.hpp): run a scene k steps, capture, run on to n; rebuild
// the scene from its particles and walls at step k (as python/mcdem/engine/checkpoint.py load
// does), restore, run the remaining steps: the state must equal the uninterrupted run byte for
// byte, across neighbour rebuilds. The scene has friction, a moving wall, Lees–Edwards shear and
// the multi-contact model (explicit with kernel_refresh > 1, and implicit). A restore with
// a wrong-sized or malformed field must throw InputError naming it and change nothing.
#include "check.hpp"

#include "mcdem/checkpoint.hpp"
#include "mcdem/simulation.hpp"

#include <cstring>
#include <functional>
#include <random>
#include <string>

using namespace mcdem;

namespace {

const Material kMat{1.0, 0.4, 1.0};  // reduced units: E = 1, rho = 1, diameter ~ 1
constexpr int kM = 6, kLayers = 4;
constexpr double kA = 0.98;  // lattice spacing (initial overlaps ~ 0.02)

Box scene_box() {
    Box b;
    b.lower = Vec3(0, 0, 0);
    b.upper = Vec3(kM * kA, kM * kA, kLayers * kA);
    b.periodic[0] = b.periodic[1] = true;  // Lees–Edwards in x-y, walls along z
    b.periodic[2] = false;
    b.shear_rate = 0.02;
    return b;
}

ContactModelParams scene_model() {
    ContactModelParams m;
    m.normal = NormalLawKind::hertz;
    m.restitution = 0.6;
    m.friction = 0.4;
    return m;
}

struct Walls {
    std::vector<Vec3> point, normal, velocity;
};

// An empty simulation of the scene (box, model, dt, skin, gravity, material).
Simulation empty_scene(const MultiContactParams& mc) {
    Simulation s(scene_box(), scene_model(), mc, 0.02);
    s.add_material(kMat);
    s.set_skin(0.05);
    s.set_gravity(Vec3(0, 0, -1e-3));
    return s;
}

// The scene at step 0: a jittered lattice between a fixed bottom wall and a platen moving down.
Simulation make_scene(const MultiContactParams& mc) {
    Simulation s = empty_scene(mc);
    const double top = kLayers * kA;
    s.add_wall(Vec3(0, 0, 0), Vec3(0, 0, 1), Vec3::Zero(), -1);
    s.add_wall(Vec3(0, 0, top), Vec3(0, 0, -1), Vec3(0, 0, -2e-3), -1);
    std::mt19937_64 g(11);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    const Index n = kM * kM * kLayers;
    std::vector<double> x(3 * n), v(3 * n), r(n);
    for (Index k = 0; k < n; ++k) {
        const int ix = k % kM, iy = (k / kM) % kM, iz = k / (kM * kM);
        x[3 * k] = (ix + 0.5) * kA + 0.03 * u(g);
        x[3 * k + 1] = (iy + 0.5) * kA + 0.03 * u(g);
        x[3 * k + 2] = (iz + 0.5) * kA;
        v[3 * k] = 0.02 * x[3 * k + 1] + 1e-3 * u(g);  // the imposed shear flow + noise
        v[3 * k + 1] = 1e-3 * u(g);
        v[3 * k + 2] = 1e-3 * u(g);
        r[k] = 0.5 * (1.0 + 0.01 * u(g));
    }
    s.add_particles(n, x.data(), r.data(), v.data(), nullptr, nullptr, 0, nullptr);
    return s;
}

// What a checkpoint file holds besides the RestartState, rebuilt into a new simulation.
Simulation rebuild_from(const Simulation& a) {
    Simulation b = empty_scene(a.multicontact());
    for (const Wall& w : a.walls()) b.add_wall(w.point, w.normal, w.velocity, w.material);
    const Particles& p = a.particles();
    b.add_particles(p.size(), p.x.data(), p.radius.data(), p.v.data(), p.omega.data(), nullptr, 0,
                    p.id.data());
    b.set_masses(p.mass.data());
    b.set_time(a.time(), a.step_count());
    return b;
}

template <class T>
bool same_bytes(const std::vector<T>& a, const std::vector<T>& b) {
    return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0;
}

bool same_state(const RestartState& a, const RestartState& b) {
    const auto& ka = a.mc_kernel_cache;
    const auto& kb = b.mc_kernel_cache;
    return same_bytes(a.forces, b.forces) && same_bytes(a.torques, b.torques) &&
           same_bytes(a.nl_offsets, b.nl_offsets) && same_bytes(a.nl_j, b.nl_j) &&
           same_bytes(a.nl_disp, b.nl_disp) &&
           std::memcmp(&a.nl_time_since_build, &b.nl_time_since_build, sizeof(double)) == 0 &&
           a.nl_r_cut_max == b.nl_r_cut_max && a.nl_n_builds == b.nl_n_builds &&
           same_bytes(a.pair_fn, b.pair_fn) && same_bytes(a.pair_history, b.pair_history) &&
           same_bytes(a.wall_fn, b.wall_fn) && same_bytes(a.wall_history, b.wall_history) &&
           same_bytes(a.pair_force, b.pair_force) && same_bytes(a.wall_force, b.wall_force) &&
           same_bytes(a.pair_correction, b.pair_correction) &&
           same_bytes(a.wall_correction, b.wall_correction) &&
           std::memcmp(&a.shear_offset, &b.shear_offset, sizeof(double)) == 0 &&
           a.forces_valid == b.forces_valid && ka.valid == kb.valid && ka.n_builds == kb.n_builds &&
           ka.n == kb.n && ka.n_pairs == kb.n_pairs && ka.n_walls == kb.n_walls &&
           ka.contact_points == kb.contact_points && ka.gamma == kb.gamma &&
           same_bytes(ka.m, kb.m) && same_bytes(ka.f, kb.f) && same_bytes(ka.k, kb.k);
}

// Runs the scene to n_total, and from a capture at k_capture, and checks that the continued
// run matches the uninterrupted one byte for byte (and that the run was a real test).
void check_continuation(const MultiContactParams& mc, int k_capture, int n_total) {
    Simulation a = make_scene(mc);
    a.run(k_capture);
    const RestartState st = capture_restart(a);
    Simulation b = rebuild_from(a);
    a.run(n_total - k_capture);
    restore_restart(b, st);
    b.run(n_total - k_capture);

    const Particles &pa = a.particles(), &pb = b.particles();
    CHECK(same_bytes(pa.x, pb.x));
    CHECK(same_bytes(pa.v, pb.v));
    CHECK(same_bytes(pa.omega, pb.omega));
    CHECK(same_bytes(pa.f, pb.f));
    CHECK(same_bytes(pa.torque, pb.torque));
    CHECK(same_bytes(a.pair_history(), b.pair_history()));
    CHECK(same_bytes(a.wall_history(), b.wall_history()));
    CHECK(same_state(capture_restart(a), capture_restart(b)));
    CHECK(a.walls()[1].point == b.walls()[1].point);
    // a real test: neighbour rebuilds after the capture, contacts with history and with the
    // walls (the platen pressing), multi-contact corrections
    CHECK(a.neighbors().n_builds > st.nl_n_builds);
    CHECK(b.neighbors().n_builds == a.neighbors().n_builds);
    double hist = 0.0, corr = 0.0;
    for (double h : a.pair_history()) hist = std::max(hist, std::abs(h));
    for (double c : a.pair_correction()) corr = std::max(corr, std::abs(c));
    CHECK(hist > 0.0);
    CHECK(corr > 0.0);
    CHECK(a.wall_forces()[5] > 0.0);  // z force of the particles on the platen (wall 1)
    std::fprintf(stderr,
                 "    capture at step %d (%lld builds), end at %d (%lld builds), %d pairs\n",
                 k_capture, static_cast<long long>(st.nl_n_builds), n_total,
                 static_cast<long long>(a.neighbors().n_builds), a.neighbors().n_pairs());
}

MultiContactParams explicit_mc() {
    MultiContactParams mc;
    mc.enabled = true;
    mc.gamma = 1.0;
    mc.kernel_refresh = 3;
    return mc;
}

}  // namespace

TEST(restart_explicit_mc_kernel_cache_bit_identical) {
    // capture at step 151: the next step (152) reuses the cached kernel matrices
    check_continuation(explicit_mc(), 151, 400);
    Simulation a = make_scene(explicit_mc());
    a.run(151);
    const RestartState st = capture_restart(a);
    CHECK(st.mc_kernel_cache.valid);
    CHECK(!st.mc_kernel_cache.k.empty());
    // the cache matters: restoring without it changes the continuation
    RestartState no_cache = st;
    no_cache.mc_kernel_cache = RestartState::KernelCache{};
    Simulation b = rebuild_from(a);
    restore_restart(b, no_cache);
    a.run(1);
    b.run(1);
    CHECK(!same_bytes(a.particles().f, b.particles().f));
}

TEST(restart_implicit_mc_bit_identical) {
    MultiContactParams mc;
    mc.enabled = true;
    mc.gamma = 1.0;
    mc.mode = MCMode::implicit;
    check_continuation(mc, 151, 400);
}

TEST(restart_of_a_never_built_list) {
    // captured before any force evaluation: the restored list is built at the first step
    Simulation a = make_scene(explicit_mc());
    const RestartState st = capture_restart(a);
    CHECK(st.nl_offsets.empty());
    Simulation b = rebuild_from(a);
    restore_restart(b, st);
    a.run(20);
    b.run(20);
    CHECK(same_bytes(a.particles().x, b.particles().x));
    CHECK(same_bytes(a.particles().f, b.particles().f));
}

TEST(restore_rejects_wrong_sized_and_malformed_fields) {
    Simulation a = make_scene(explicit_mc());
    a.run(151);
    const RestartState good = capture_restart(a);
    using Edit = std::function<void(RestartState&)>;
    const std::vector<std::pair<std::string, Edit>> cases = {
        {"forces", [](RestartState& s) { s.forces.push_back(0.0); }},
        {"torques", [](RestartState& s) { s.torques.pop_back(); }},
        {"nl_offsets", [](RestartState& s) { s.nl_offsets.pop_back(); }},
        {"nl_offsets", [](RestartState& s) { s.nl_offsets[0] = 1; }},
        {"nl_offsets", [](RestartState& s) { std::swap(s.nl_offsets[3], s.nl_offsets[40]); }},
        {"nl_j", [](RestartState& s) { s.nl_j.push_back(1); }},
        {"nl_j", [](RestartState& s) { s.nl_j[s.nl_offsets[2]] = 100000; }},  // j >= N
        {"nl_j", [](RestartState& s) { s.nl_j[s.nl_offsets[5]] = 5; }},       // j == i
        {"nl_disp", [](RestartState& s) { s.nl_disp.resize(3); }},
        {"nl_time_since_build", [](RestartState& s) { s.nl_time_since_build = std::nan(""); }},
        {"pair_fn", [](RestartState& s) { s.pair_fn.pop_back(); }},
        {"pair_history", [](RestartState& s) { s.pair_history.clear(); }},
        {"wall_fn", [](RestartState& s) { s.wall_fn.push_back(0.0); }},
        {"wall_history", [](RestartState& s) { s.wall_history.resize(6); }},
        {"pair_force", [](RestartState& s) { s.pair_force.resize(s.pair_force.size() + 3); }},
        {"wall_force", [](RestartState& s) { s.wall_force.clear(); }},
        {"pair_correction", [](RestartState& s) { s.pair_correction.pop_back(); }},
        {"wall_correction", [](RestartState& s) { s.wall_correction.clear(); }},
        {"mc_kernel_cache.m", [](RestartState& s) { s.mc_kernel_cache.m.pop_back(); }},
        {"mc_kernel_cache.m", [](RestartState& s) { s.mc_kernel_cache.m[0] = -1; }},
        {"mc_kernel_cache.f", [](RestartState& s) { s.mc_kernel_cache.m[7] += 1000000; }},
        {"mc_kernel_cache.k",
         [](RestartState& s) {
             s.mc_kernel_cache.m[7] += 1;
             s.mc_kernel_cache.f.push_back(0);
         }},
        {"mc_kernel_cache.f", [](RestartState& s) { s.mc_kernel_cache.f.push_back(0); }},
        {"mc_kernel_cache.k", [](RestartState& s) { s.mc_kernel_cache.k.pop_back(); }},
        {"mc_kernel_cache", [](RestartState& s) { s.mc_kernel_cache.n = -1; }},
        {"forces_valid",
         [](RestartState& s) {
             s.nl_offsets.clear();
             s.nl_j.clear();
             s.nl_disp.clear();
         }},
    };
    Simulation b = rebuild_from(a);
    const RestartState before = capture_restart(b);
    for (const auto& [field, edit] : cases) {
        RestartState s = good;
        edit(s);
        std::string what;
        try {
            restore_restart(b, s);
        } catch (const InputError& e) {
            what = e.what();
        }
        const bool named = what.find("restart state: " + field + ":") != std::string::npos;
        CHECK(named);
        if (!named) std::fprintf(stderr, "    %s: got '%s'\n", field.c_str(), what.c_str());
    }
    CHECK(same_state(capture_restart(b), before));  // rejected restores change nothing
    // a model without friction and multi-contact has no history and no corrections
    Simulation c(scene_box(), ContactModelParams{}, MultiContactParams{}, 0.02);
    c.add_material(kMat);
    for (const Wall& w : a.walls()) c.add_wall(w.point, w.normal, w.velocity, w.material);
    const Particles& p = a.particles();
    c.add_particles(p.size(), p.x.data(), p.radius.data(), p.v.data(), nullptr, nullptr, 0,
                    nullptr);
    bool threw = false;
    try {
        restore_restart(c, good);
    } catch (const InputError& e) {
        threw = std::string(e.what()).find("pair_history") != std::string::npos;
    }
    CHECK(threw);
    // the good state restores
    restore_restart(b, good);
    CHECK(same_state(capture_restart(b), good));
}

int main() { return mcdem_test::run_all(); }
