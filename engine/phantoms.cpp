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
