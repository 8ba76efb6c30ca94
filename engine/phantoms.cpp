#include "engine/phantoms.h"

#include <cmath>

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

}  // namespace voxsphere::engine
