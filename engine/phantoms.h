#pragma once
/// Built-in phantoms for `voxsphere demo` and the tests (DESIGN §5 ids), generated in code.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "engine/image.h"

namespace voxsphere::engine {

struct Phantom {
    std::string id;
    LabelImage image;  ///< binary (0/1), spacing 1, with a background margin of ≥ 2 voxels
};

/// ellipsoid (semi-axes 20, 12, 8 voxels), cube_concavity (40³ cube with a 16³ cubic
/// concavity in the middle of its +z face, Fig. 2.1), bar (6×6×60), bent_bar (an L of two
/// 6×6 bars, 40 and 30 voxels long), protrusions (a ball of radius 10 with four 3×3 arms of
/// length 24 along ±x and ±y).
[[nodiscard]] std::vector<Phantom> demo_phantoms();

/// The hierarchy's stress set (issue #5): bar_1x20 (5×5×100), bar_1x40 (4×4×160), u_shape (two
/// 5×5×40 bars joined by a 5×5×30 one), spiral_ramp (a helical strip: radii 8..16, 3 voxels
/// thick, two turns rising 12 voxels each), eight_arms (a ball of radius 7 with eight arms of
/// radius 1.6 and length 24 at 45° steps in one plane), thin_plate (40×30×3) and hand (a
/// 20×16×6 palm with four 4×4 fingers of length 20 and a 4×4 thumb of length 12).
[[nodiscard]] std::vector<Phantom> stress_phantoms();

/// One of demo_phantoms() by id. \throws InvalidInput for an unknown id.
[[nodiscard]] Phantom demo_phantom(const std::string& id);

/// A bumpy star-shaped blob (Paper I's use case): the voxels x with ‖x − c‖ ≤ ρ(u),
/// ρ(u) = radius · (1 + amplitude · (0.6 sin²θ cos 4φ + 0.4 cos 3θ)), u = (x − c)/‖x − c‖ with
/// polar angle θ and azimuth φ; star-shaped about c (kernel around the centre) for amplitude
/// well below 1. Spacing 1, margin ≥ 2. \throws InvalidInput for radius ≤ 0 or amplitude ∉ [0, 0.5].
[[nodiscard]] LabelImage star_blob(double radius, double amplitude);

/// Phantom `index` of a batch of varied shapes and sizes for throughput runs (`voxsphere demo
/// --generate N`, scripts/bench_batch.sh): id `gen_<index>`, shape cycling through ellipsoid,
/// blob (star_blob), box, capsule and bent bar, with random proportions and a size drawn
/// log-uniformly so that the voxel-face surface has ~[min_vertices, max_vertices] vertices.
/// `shape` receives the shape's name. Deterministic in (index, seed).
[[nodiscard]] Phantom generated_phantom(int64_t index, uint64_t seed, std::string& shape,
                                        double min_vertices = 2000, double max_vertices = 30000);

/// A binary image of `size` voxels (spacing 1) whose voxel (x,y,z) is set when inside(x,y,z).
template <class Inside>
LabelImage make_binary_image(std::array<int64_t, 3> size, Inside inside) {
    LabelImage image;
    image.frame.size = size;
    image.labels.assign(static_cast<size_t>(image.frame.voxel_count()), 0);
    for (int64_t z = 0; z < size[2]; ++z)
        for (int64_t y = 0; y < size[1]; ++y)
            for (int64_t x = 0; x < size[0]; ++x)
                if (inside(x, y, z)) image.labels[image.frame.linear(x, y, z)] = 1;
    return image;
}

}  // namespace voxsphere::engine
