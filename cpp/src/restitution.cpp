// Exact restitution <-> damping-ratio maps for the damping form of mcdem/contact/damping.hpp:
// the checks shared by every law, then the law's own map (HertzLaw's is defined here).
#include "mcdem/contact/damping.hpp"
#include "mcdem/types.hpp"

#include <cmath>
#include <map>
#include <mutex>
#include <string>

namespace mcdem {

// Head-on Hertz collision in reduced units: x'' = -x^(3/2) - c x^(1/4) x', x(0) = 0,
// x'(0) = 1, c = zeta sqrt(3/2). Returns the exit speed -x'(t_end) (RK4, h = 1e-4; the
// crossing x = 0 is located by cubic Hermite interpolation).
double HertzLaw::restitution(double zeta) {
    const double c = zeta * std::sqrt(1.5);
    auto acc = [c](double x, double v) {
        const double xp = x > 0.0 ? x : 0.0;
        return -xp * std::sqrt(xp) - c * std::sqrt(std::sqrt(xp)) * v;
    };
    const double h = 1e-4;
    double x = 0.0, v = 1.0;
    for (int s = 0; s < 2000000; ++s) {
        const double k1x = v, k1v = acc(x, v);
        const double k2x = v + 0.5 * h * k1v, k2v = acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v);
        const double k3x = v + 0.5 * h * k2v, k3v = acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v);
        const double k4x = v + h * k3v, k4v = acc(x + h * k3x, v + h * k3v);
        const double xn = x + h / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x);
        const double vn = v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v);
        if (s > 0 && xn <= 0.0) {
            // root of the Hermite cubic through (x, v) and (xn, vn) on [0, h], by bisection
            auto herm = [&](double t) {
                const double u = t / h, u2 = u * u, u3 = u2 * u;
                return (2 * u3 - 3 * u2 + 1) * x + (u3 - 2 * u2 + u) * h * v +
                       (-2 * u3 + 3 * u2) * xn + (u3 - u2) * h * vn;
            };
            double lo = 0.0, hi = h;
            for (int it = 0; it < 60; ++it) {
                const double mid = 0.5 * (lo + hi);
                (herm(mid) > 0.0 ? lo : hi) = mid;
            }
            const double u = 0.5 * (lo + hi) / h;
            // derivative of the Hermite cubic
            const double dv = ((6 * u * u - 6 * u) * x + (3 * u * u - 4 * u + 1) * h * v +
                               (-6 * u * u + 6 * u) * xn + (3 * u * u - 2 * u) * h * vn) /
                              h;
            return -dv;
        }
        if (vn < 0.0 && xn < 1e-300) return 0.0;
        x = xn;
        v = vn;
    }
    return 0.0;  // overdamped: never leaves (e = 0)
}

double HertzLaw::damping_ratio(double e) {
    static std::mutex mtx;
    static std::map<double, double> cache;
    {
        std::lock_guard<std::mutex> lock(mtx);
        auto it = cache.find(e);
        if (it != cache.end()) return it->second;
    }
    // bisection on the monotone map e(zeta); the LIGGGHTS value brackets from below
    double lo = 0.0, hi = 1.0;
    while (restitution(hi) > e) hi *= 2.0;
    for (int it = 0; it < 60 && hi - lo > 1e-13 * hi; ++it) {
        const double mid = 0.5 * (lo + hi);
        (restitution(mid) > e ? lo : hi) = mid;
    }
    const double zeta = 0.5 * (lo + hi);
    std::lock_guard<std::mutex> lock(mtx);
    cache[e] = zeta;
    return zeta;
}

double restitution_from_damping_ratio(NormalLawKind law, double zeta) {
    if (!(zeta >= 0.0)) throw InputError("damping ratio must be >= 0");
    if (zeta == 0.0) return 1.0;
    return visit_normal_law(law, [&](auto t) { return decltype(t)::type::restitution(zeta); });
}

double damping_ratio_from_restitution(NormalLawKind law, double e) {
    if (!(e > 0.0 && e <= 1.0))
        throw InputError("restitution must be in (0, 1], got " + std::to_string(e));
    if (e == 1.0) return 0.0;
    return visit_normal_law(law, [&](auto t) { return decltype(t)::type::damping_ratio(e); });
}

}  // namespace mcdem
