// mcdem/box.hpp — simulation box: open or periodic per axis, optional Lees–Edwards shear.
//
// Lees–Edwards (LE) convention (shear flow u = shear_rate * (y - y_lo) * e_x):
//   the images of particle j across y are at
//       x_j + k_y * offset + k_x * L_x,   y_j + k_y * L_y,   z_j + k_z * L_z
//   with velocity v_j + k_y * shear_rate * L_y * e_x, where offset = shear_rate * L_y * t
//   (mod L_x) is accumulated by advance(dt). A particle leaving through y = y_hi re-enters
//   at y_lo with x -= offset and v_x -= shear_rate * L_y (and the reverse through y_lo).
//   LE needs periodic x and y. References: Lees & Edwards, J. Phys. C 5 (1972) 1921;
//   Allen & Tildesley, Computer Simulation of Liquids (2nd ed.) §5.7.
#pragma once

#include "mcdem/types.hpp"

#include <cmath>

namespace mcdem {

struct Box {
    Vec3 lower = Vec3::Zero();  // [m]
    Vec3 upper = Vec3::Ones();  // [m]
    bool periodic[3] = {false, false, false};
    double shear_rate = 0.0;    // [1/s]  Lees–Edwards, flow x, gradient y
    double shear_offset = 0.0;  // [m]    current image shift in x, in [0, L_x)

    Vec3 length() const { return upper - lower; }
    double volume() const {
        Vec3 l = length();
        return l[0] * l[1] * l[2];
    }
    bool sheared() const { return shear_rate != 0.0; }

    // Advance the LE image offset by one time step.
    void advance(double dt) {
        if (!sheared()) return;
        const double lx = upper[0] - lower[0];
        shear_offset = std::fmod(shear_offset + shear_rate * (upper[1] - lower[1]) * dt, lx);
        if (shear_offset < 0.0) shear_offset += lx;
    }

    // Minimum image of d = x_i - x_j (in place); dv (relative velocity v_i - v_j) receives
    // the LE image velocity. Valid for |d| < L/2 in each periodic dimension.
    void minimum_image(Vec3& d, Vec3& dv) const { image().apply(d, dv); }
    void minimum_image(Vec3& d) const { image().apply(d); }

    // Wrap a position into the primary cell (periodic axes); LE crossings also shift x and
    // change v_x. Returns nothing; open axes are left untouched.
    void wrap(double* x, double* v) const {
        if (periodic[1]) {
            const double ly = upper[1] - lower[1];
            const double ky = std::floor((x[1] - lower[1]) / ly);
            if (ky != 0.0) {
                x[1] -= ky * ly;
                if (x[1] >= upper[1]) x[1] = lower[1];  // guard against round-off to upper
                x[0] -= ky * shear_offset;
                v[0] -= ky * shear_rate * ly;
            }
        }
        for (int a : {0, 2}) {
            if (!periodic[a]) continue;
            const double l = upper[a] - lower[a];
            const double k = std::floor((x[a] - lower[a]) / l);
            if (k != 0.0) {
                x[a] -= k * l;
                if (x[a] >= upper[a]) x[a] = lower[a];
            }
        }
    }

    // The box's minimum-image constants as values (Image): a force loop copies them once, so
    // they stay in registers instead of being reloaded from the box after every store of a
    // double (which the compiler must assume could alias them). Same arithmetic as always.
    struct Image {
        bool px, py, pz;
        double lx, ly, lz, half_lx, half_ly, half_lz, offset, rate;
        void apply(Vec3& d, Vec3& dv) const {
            if (py) {
                // the common case |d| <= L/2 needs no rounding call (nearbyint is a libm call
                // without SSE4.1; ~3 per pair per step)
                const double ky = std::abs(d[1]) > half_ly ? std::nearbyint(d[1] / ly) : 0.0;
                if (ky != 0.0) {
                    d[1] -= ky * ly;
                    d[0] -= ky * offset;
                    dv[0] -= ky * rate * ly;
                }
            }
            if (px && std::abs(d[0]) > half_lx) d[0] -= lx * std::nearbyint(d[0] / lx);
            if (pz && std::abs(d[2]) > half_lz) d[2] -= lz * std::nearbyint(d[2] / lz);
        }
        void apply(Vec3& d) const {
            Vec3 dv = Vec3::Zero();
            apply(d, dv);
        }
    };
    Image image() const {
        const double lx = upper[0] - lower[0], ly = upper[1] - lower[1], lz = upper[2] - lower[2];
        return {periodic[0], periodic[1], periodic[2], lx,           ly,        lz,
                0.5 * lx,    0.5 * ly,    0.5 * lz,    shear_offset, shear_rate};
    }

    // Streaming (affine) velocity of the imposed shear flow at height y [m/s] along x.
    double stream_velocity(double y) const { return shear_rate * (y - lower[1]); }
};

}  // namespace mcdem
