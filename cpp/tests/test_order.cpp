// C++ tests of the internal particle order (neighbor.hpp spatial_order / renumber,
// Simulation's working copy): the spatial order is a pure function of the positions and the
// user indices, a renumbering carries every pair's history to the same physical pair (the
// spring of a reversed pair negated), and a sorted simulation keeps the user's order at its
// interface while its history follows the pairs through re-sorts.
#include "check.hpp"

#include "mcdem/neighbor.hpp"
#include "mcdem/simulation.hpp"

#include <algorithm>
#include <map>
#include <numeric>
#include <random>
#include <utility>

using namespace mcdem;

namespace {

Box periodic_box(double l) {
    Box b;
    b.lower = Vec3(0, 0, 0);
    b.upper = Vec3(l, l, l);
    b.periodic[0] = b.periodic[1] = b.periodic[2] = true;
    return b;
}

// n particles of radius ~0.5 at random positions in a periodic cube of edge l
Particles random_particles(Index n, double l, unsigned seed) {
    std::mt19937_64 g(seed);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    Particles p;
    p.resize(n);
    for (Index k = 0; k < n; ++k) {
        for (int a = 0; a < 3; ++a) p.x[3 * k + a] = l * u(g);
        p.radius[k] = 0.5 * (0.95 + 0.1 * u(g));
        p.id[k] = k;
    }
    return p;
}

std::vector<Index> random_permutation(Index n, unsigned seed) {
    std::vector<Index> perm(n);
    std::iota(perm.begin(), perm.end(), 0);
    std::shuffle(perm.begin(), perm.end(), std::mt19937_64(seed));
    return perm;
}

// p in the numbering perm: particle k of the result is p's particle perm[k]
Particles permuted(const Particles& p, const std::vector<Index>& perm) {
    Particles q;
    q.resize(p.size());
    for (Index k = 0; k < p.size(); ++k) {
        for (int a = 0; a < 3; ++a) q.x[3 * k + a] = p.x[3 * perm[k] + a];
        q.radius[k] = p.radius[perm[k]];
        q.id[k] = p.id[perm[k]];
    }
    return q;
}

}  // namespace

TEST(spatial_order_is_a_function_of_positions_and_user_indices) {
    const Index n = 3000;
    const double l = 16.0;
    const Box box = periodic_box(l);
    const Particles p = random_particles(n, l, 3);
    std::vector<Index> ident(n);
    std::iota(ident.begin(), ident.end(), 0);
    const std::vector<Index> a = spatial_order(p, box, 0.1, ident);
    std::vector<char> seen(n, 0);
    for (const Index k : a) seen[k] = 1;
    CHECK(std::all_of(seen.begin(), seen.end(), [](char c) { return c == 1; }));
    // the same particles held in another numbering, visited by ascending user index
    const std::vector<Index> perm = random_permutation(n, 4);
    const Particles q = permuted(p, perm);
    std::vector<Index> visit(n);
    for (Index k = 0; k < n; ++k) visit[perm[k]] = k;
    const std::vector<Index> b = spatial_order(q, box, 0.1, visit);
    bool same = true;
    for (Index m = 0; m < n; ++m) same = same && perm[b[m]] == a[m];
    CHECK(same);
    // locality: consecutive particles are close (Morton curve of cells of edge ~1.15)
    double mean = 0.0;
    for (Index m = 1; m < n; ++m) {
        Vec3 d = row3(p.x.data(), a[m]) - row3(p.x.data(), a[m - 1]);
        box.minimum_image(d);
        mean += d.norm() / (n - 1);
    }
    CHECK(mean < 2.5);  // random order: ~0.5 l = 8
}

TEST(renumber_carries_history_to_the_same_pair) {
    const Index n = 2000;
    const double l = 13.0;
    const Box box = periodic_box(l);
    const Particles p = random_particles(n, l, 5);
    NeighborList nl;
    nl.skin = 0.3;
    std::vector<double> hist, fn;
    nl.build(p, box, {});
    CHECK(nl.n_pairs() > 2 * n);
    // an antisymmetric vector and a symmetric scalar of the two (user) ends
    auto value = [](Index a, Index b) { return Vec3(a - b, 0.5 * (a - b), 1e-3 * (a - b)); };
    hist.resize(3 * nl.n_pairs());
    fn.resize(nl.n_pairs());
    std::map<std::pair<Index, Index>, double> fn_of;
    for (Index q = 0; q < nl.n_pairs(); ++q) {
        row3(hist.data(), q) = value(nl.i[q], nl.j[q]);
        fn[q] = nl.i[q] + 0.25 * nl.j[q];
        fn_of[{nl.i[q], nl.j[q]}] = fn[q];
    }
    const std::vector<Index> perm = random_permutation(n, 6);  // new k <- user perm[k]
    std::vector<Index> new_index(n);
    for (Index k = 0; k < n; ++k) new_index[perm[k]] = k;
    const Index np = nl.n_pairs();
    nl.renumber(new_index, {{&hist, 3, true}, {&fn, 1, false}});
    CHECK(nl.n_pairs() == np);
    std::size_t found = 0;
    bool rows_ok = true, values_ok = true;
    for (Index k = 0; k < n; ++k)
        for (Index q = nl.offsets[k]; q < nl.offsets[k + 1]; ++q) {
            rows_ok = rows_ok && nl.i[q] == k && nl.j[q] > k &&
                      (q == nl.offsets[k] || nl.j[q] > nl.j[q - 1]);
            const Index a = perm[k], b = perm[nl.j[q]];  // the user ends
            const Vec3 h = row3(hist.data(), q);
            values_ok = values_ok && h == value(a, b);  // negated exactly when reversed
            const auto it = fn_of.find({std::min(a, b), std::max(a, b)});
            if (it != fn_of.end()) {
                ++found;
                values_ok = values_ok && fn[q] == it->second;
            }
        }
    CHECK(rows_ok);
    CHECK(values_ok);
    CHECK(found == fn_of.size());
    // the transpose lists every pair once under its j
    std::vector<int> count(np, 0);
    for (Index k = 0; k < n; ++k)
        for (Index s = nl.t_offsets[k]; s < nl.t_offsets[k + 1]; ++s) {
            CHECK(nl.j[nl.t_pairs[s]] == k);
            ++count[nl.t_pairs[s]];
        }
    CHECK(std::all_of(count.begin(), count.end(), [](int c) { return c == 1; }));
}

namespace {
// A dense frictional periodic box of shuffled lattice particles (the user's order is random
// in space), rebuilt and re-sorted during the run.
Simulation dense_box(bool sort) {
    const int m = 10;
    const double a = 0.97;
    ContactModelParams model;
    model.restitution = 0.5;
    model.friction = 0.5;
    Simulation s(periodic_box(m * a), model, MultiContactParams{}, 0.02);
    s.add_material(Material{1.0, 0.3, 1.0});
    s.set_skin(0.05);
    s.set_spatial_sort(sort);
    const Index n = m * m * m;
    const std::vector<Index> site = random_permutation(n, 7);
    std::mt19937_64 g(8);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    std::vector<double> x(3 * n), v(3 * n), r(n);
    for (Index k = 0; k < n; ++k) {
        const Index c = site[k];
        x[3 * k] = (c % m + 0.5) * a + 0.02 * u(g);
        x[3 * k + 1] = ((c / m) % m + 0.5) * a + 0.02 * u(g);
        x[3 * k + 2] = (c / (m * m) + 0.5) * a + 0.02 * u(g);
        for (int d = 0; d < 3; ++d) v[3 * k + d] = 0.05 * u(g);
        r[k] = 0.5 * (1.0 + 0.01 * u(g));
    }
    s.add_particles(n, x.data(), r.data(), v.data(), nullptr, nullptr, 0, nullptr);
    return s;
}

// tangential springs keyed by the user pair (a < b), oriented as "a relative to b"
std::map<std::pair<Index, Index>, Vec3> history_by_user_pair(const Simulation& s) {
    std::map<std::pair<Index, Index>, Vec3> out;
    const NeighborList& nl = s.neighbors();
    for (Index q = 0; q < nl.n_pairs(); ++q) {
        const Vec3 h = row3(s.pair_history().data(), q);
        if (h.squaredNorm() == 0.0) continue;
        const Index a = s.to_user(nl.i[q]), b = s.to_user(nl.j[q]);
        out[{std::min(a, b), std::max(a, b)}] = a < b ? h : Vec3(-h);
    }
    return out;
}
}  // namespace

TEST(sorted_simulation_keeps_user_order_and_history) {
    Simulation a = dense_box(true), b = dense_box(false);
    // short enough that the summation-order rounding has not grown (it does, chaotically)
    for (int chunk = 0; chunk < 6; ++chunk) {
        a.run(5);
        b.run(5);
    }
    CHECK(a.n_reorders() >= 1 && b.n_reorders() == 0);
    CHECK(a.neighbors().n_builds >= 2);
    CHECK(!a.order().empty());
    const Particles &pa = a.particles(), &pb = b.particles();
    for (Index k = 0; k < pa.size(); ++k) CHECK(pa.id[k] == k && pb.id[k] == k);
    double dx = 0.0, df = 0.0, fmax = 0.0;
    for (std::size_t c = 0; c < pa.x.size(); ++c) {
        dx = std::max(dx, std::abs(pa.x[c] - pb.x[c]));
        df = std::max(df, std::abs(pa.f[c] - pb.f[c]));
        fmax = std::max(fmax, std::abs(pb.f[c]));
    }
    CHECK(dx < 1e-12);
    CHECK(df < 1e-8 * fmax);
    const auto ha = history_by_user_pair(a), hb = history_by_user_pair(b);
    CHECK(ha.size() == hb.size() && ha.size() > 1000);
    double dh = 0.0, hmax = 0.0;
    for (const auto& [key, h] : hb) {
        const auto it = ha.find(key);
        CHECK(it != ha.end());
        if (it != ha.end()) dh = std::max(dh, (it->second - h).norm());
        hmax = std::max(hmax, h.norm());
    }
    CHECK(hmax > 0.0 && dh < 1e-8 * hmax);
}

int main() { return mcdem_test::run_all(); }
