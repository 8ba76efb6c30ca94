#include "engine/phantoms.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include "engine/errors.h"

namespace voxsphere::engine {

namespace {

bool in_box(int64_t x, int64_t y, int64_t z, int64_t x0, int64_t y0, int64_t z0, int64_t sx,
            int64_t sy, int64_t sz) {
    return x >= x0 && x < x0 + sx && y >= y0 && y < y0 + sy && z >= z0 && z < z0 + sz;
}

}  // namespace

std::vector<Phantom> demo_phantoms() {
    std::vector<Phantom> out;
    {
        const double a = 20, b = 12, c = 8;
        out.push_back({"ellipsoid", make_binary_image({45, 29, 21}, [&](auto x, auto y, auto z) {
                           const double dx = static_cast<double>(x) - 22.0;
                           const double dy = static_cast<double>(y) - 14.0;
                           const double dz = static_cast<double>(z) - 10.0;
                           return dx * dx / (a * a) + dy * dy / (b * b) + dz * dz / (c * c) <= 1.0;
                       })});
    }
    out.push_back({"cube_concavity", make_binary_image({44, 44, 44}, [](auto x, auto y, auto z) {
                       return in_box(x, y, z, 2, 2, 2, 40, 40, 40) &&
                              !in_box(x, y, z, 14, 14, 26, 16, 16, 16);
                   })});
    out.push_back({"bar", make_binary_image({10, 10, 64}, [](auto x, auto y, auto z) {
                       return in_box(x, y, z, 2, 2, 2, 6, 6, 60);
                   })});
    out.push_back({"bent_bar", make_binary_image({38, 10, 46}, [](auto x, auto y, auto z) {
                       return in_box(x, y, z, 2, 2, 2, 6, 6, 42) ||
                              in_box(x, y, z, 2, 2, 2, 34, 6, 6);
                   })});
    out.push_back({"protrusions", make_binary_image({73, 73, 25}, [](auto x, auto y, auto z) {
                       const int64_t c = 36, cz = 12;
                       const int64_t dx = x - c, dy = y - c, dz = z - cz;
                       if (dx * dx + dy * dy + dz * dz <= 100) return true;
                       const bool thin_z = dz >= -1 && dz <= 1;
                       const bool arm_x = dy >= -1 && dy <= 1 && dx >= -34 && dx <= 34;
                       const bool arm_y = dx >= -1 && dx <= 1 && dy >= -34 && dy <= 34;
                       return thin_z && (arm_x || arm_y);
                   })});
    return out;
}

std::vector<Phantom> stress_phantoms() {
    std::vector<Phantom> out;
    out.push_back({"bar_1x20", make_binary_image({9, 9, 104}, [](auto x, auto y, auto z) {
                       return in_box(x, y, z, 2, 2, 2, 5, 5, 100);
                   })});
    out.push_back({"bar_1x40", make_binary_image({8, 8, 164}, [](auto x, auto y, auto z) {
                       return in_box(x, y, z, 2, 2, 2, 4, 4, 160);
                   })});
    out.push_back({"u_shape", make_binary_image({34, 9, 44}, [](auto x, auto y, auto z) {
                       return in_box(x, y, z, 2, 2, 2, 5, 5, 40) ||
                              in_box(x, y, z, 27, 2, 2, 5, 5, 40) ||
                              in_box(x, y, z, 2, 2, 2, 30, 5, 5);
                   })});
    out.push_back({"spiral_ramp", make_binary_image({37, 37, 32}, [](auto x, auto y, auto z) {
                       const double dx = static_cast<double>(x) - 18.0;
                       const double dy = static_cast<double>(y) - 18.0;
                       const double r = std::sqrt(dx * dx + dy * dy);
                       if (r < 8.0 || r > 16.0) return false;
                       double a = std::atan2(dy, dx);
                       if (a < 0.0) a += 2.0 * M_PI;
                       for (int turn = 0; turn < 2; ++turn) {
                           const double h = 2.0 + 12.0 * (a + 2.0 * M_PI * turn) / (2.0 * M_PI);
                           const auto zz = static_cast<double>(z);
                           if (zz >= h && zz < h + 3.0) return true;
                       }
                       return false;
                   })});
    out.push_back({"eight_arms", make_binary_image({67, 67, 19}, [](auto x, auto y, auto z) {
                       const double dx = static_cast<double>(x) - 33.0;
                       const double dy = static_cast<double>(y) - 33.0;
                       const double dz = static_cast<double>(z) - 9.0;
                       if (dx * dx + dy * dy + dz * dz <= 49.0) return true;
                       for (int k = 0; k < 8; ++k) {
                           const double c = std::cos(k * M_PI / 4.0), s = std::sin(k * M_PI / 4.0);
                           const double t = dx * c + dy * s;  // along the arm
                           const double q = -dx * s + dy * c;
                           if (t >= 0.0 && t <= 31.0 && q * q + dz * dz <= 1.6 * 1.6) return true;
                       }
                       return false;
                   })});
    out.push_back({"thin_plate", make_binary_image({44, 34, 7}, [](auto x, auto y, auto z) {
                       return in_box(x, y, z, 2, 2, 2, 40, 30, 3);
                   })});
    out.push_back({"hand", make_binary_image({38, 42, 10}, [](auto x, auto y, auto z) {
                       if (in_box(x, y, z, 14, 2, 2, 20, 16, 6)) return true;  // palm
                       for (int f = 0; f < 4; ++f)                            // fingers
                           if (in_box(x, y, z, 14 + 5 * f + (f > 0 ? 1 : 0), 18, 3, 4, 20, 4))
                               return true;
                       return in_box(x, y, z, 2, 8, 3, 12, 4, 4);  // thumb
                   })});
    return out;
}

Phantom demo_phantom(const std::string& id) {
    for (auto& p : demo_phantoms())
        if (p.id == id) return p;
    throw InvalidInput("unknown phantom '" + id + "'");
}

LabelImage star_blob(double radius, double amplitude) {
    if (!(radius > 0.0) || !(amplitude >= 0.0 && amplitude <= 0.5))
        throw InvalidInput("star_blob: radius must be > 0 and amplitude in [0, 0.5]");
    const double reach = radius * (1.0 + amplitude);
    const auto c = static_cast<int64_t>(std::ceil(reach)) + 3;
    return make_binary_image({2 * c + 1, 2 * c + 1, 2 * c + 1}, [&](auto x, auto y, auto z) {
        const double dx = static_cast<double>(x - c), dy = static_cast<double>(y - c),
                     dz = static_cast<double>(z - c);
        const double d = std::sqrt(dx * dx + dy * dy + dz * dz);
        if (d == 0.0) return true;
        const double cos_t = dz / d, sin2_t = 1.0 - cos_t * cos_t;
        const double phi = std::atan2(dy, dx);
        const double cos3t = 4.0 * cos_t * cos_t * cos_t - 3.0 * cos_t;
        return d <= radius * (1.0 + amplitude * (0.6 * sin2_t * std::cos(4.0 * phi) + 0.4 * cos3t));
    });
}

Phantom generated_phantom(int64_t index, uint64_t seed, std::string& shape,
                          double min_vertices, double max_vertices) {
    // One generator per phantom: phantom i does not depend on how many came before.
    std::mt19937_64 rng(seed * 0x9E3779B97F4A7C15ULL + static_cast<uint64_t>(index));
    auto uniform = [&](double lo, double hi) {
        return lo + (hi - lo) * static_cast<double>(rng() >> 11) * 0x1.0p-53;
    };
    const double vertices = std::exp(uniform(std::log(min_vertices), std::log(max_vertices)));
    const double q1 = uniform(0.5, 1.0), q2 = uniform(0.4, 1.0);
    char id[32];
    std::snprintf(id, sizeof id, "gen_%05lld", static_cast<long long>(index));
    // Voxel-face surfaces have ~1.5 vertices per unit of a smooth surface's area (staircase),
    // ~1 per unit of a box's: the scale s follows from the wanted vertex count.
    auto cube = [](double half) { return static_cast<int64_t>(std::ceil(2.0 * half)) + 6; };
    switch (index % 5) {
        case 0: {  // ellipsoid, semi-axes s, q1 s, q2 s
            shape = "ellipsoid";
            const double p = 1.6075, k = 4.0 * M_PI *
                std::pow((std::pow(q1, p) + std::pow(q2, p) + std::pow(q1 * q2, p)) / 3.0, 1.0 / p);
            const double a = std::sqrt(vertices / (1.5 * k)), b = q1 * a, c = q2 * a;
            const int64_t n = cube(a);
            const double m = 0.5 * static_cast<double>(n - 1);
            return {id, make_binary_image({n, n, n}, [&](auto x, auto y, auto z) {
                        const double dx = static_cast<double>(x) - m, dy = static_cast<double>(y) - m,
                                     dz = static_cast<double>(z) - m;
                        return dx * dx / (a * a) + dy * dy / (b * b) + dz * dz / (c * c) <= 1.0;
                    })};
        }
        case 1: {  // bumpy star-shaped blob
            shape = "blob";
            const double amplitude = uniform(0.1, 0.3);
            return {id, star_blob(std::sqrt(vertices / (1.5 * 4.0 * M_PI * (1.0 + amplitude))),
                                  amplitude)};
        }
        case 2: {  // box s × q1 s × q2 s
            shape = "box";
            const double s = std::sqrt(vertices / (2.0 * (q1 + q2 + q1 * q2)));
            const auto sx = std::max<int64_t>(2, std::lround(s)),
                       sy = std::max<int64_t>(2, std::lround(q1 * s)),
                       sz = std::max<int64_t>(2, std::lround(q2 * s));
            return {id, make_binary_image({sx + 4, sy + 4, sz + 4}, [&](auto x, auto y, auto z) {
                        return in_box(x, y, z, 2, 2, 2, sx, sy, sz);
                    })};
        }
        case 3: {  // capsule: radius r, straight length L = (4 + 4 q1) r along z
            shape = "capsule";
            const double ratio = 4.0 + 4.0 * q1;
            const double r = std::sqrt(vertices / (1.5 * (2.0 * M_PI * ratio + 4.0 * M_PI)));
            const double length = ratio * r;
            const int64_t nxy = cube(r), nz = cube(0.5 * length + r);
            const double mxy = 0.5 * static_cast<double>(nxy - 1), mz = 0.5 * static_cast<double>(nz - 1);
            return {id, make_binary_image({nxy, nxy, nz}, [&](auto x, auto y, auto z) {
                        const double dx = static_cast<double>(x) - mxy,
                                     dy = static_cast<double>(y) - mxy;
                        const double t = std::clamp(static_cast<double>(z) - mz, -0.5 * length,
                                                    0.5 * length);
                        const double dz = static_cast<double>(z) - mz - t;
                        return dx * dx + dy * dy + dz * dz <= r * r;
                    })};
        }
        default: {  // bent bar: an L of two w × w bars of lengths a and q1 a
            shape = "bent_bar";
            const double w = std::max(3.0, std::sqrt(vertices) * 0.12 * q2 + 2.0);
            const double a = std::max(2.0 * w, vertices / (4.0 * w * (1.0 + q1)));
            const auto iw = std::lround(w), ia = std::lround(a), ib = std::max(iw, std::lround(q1 * a));
            return {id, make_binary_image({ib + 4, iw + 4, ia + 4}, [&](auto x, auto y, auto z) {
                        return in_box(x, y, z, 2, 2, 2, iw, iw, ia) ||
                               in_box(x, y, z, 2, 2, 2, ib, iw, iw);
                    })};
        }
    }
}

}  // namespace voxsphere::engine
