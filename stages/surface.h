#pragma once
/// `surface` (thesis §2.2.1, Alg. 1): the closed surface of voxel faces separating the object from
/// the background, triangulated with one diagonal per face, with Alg. 1 neighbour rings.
#include <cstdint>

#include "engine/image.h"
#include "engine/mesh.h"

namespace voxsphere::stages {

enum class Diagonal {
    parallel,   ///< the diagonal through the face's first corner: one direction per plane
    alternate,  ///< the diagonal through the corners with even lattice parity
};

struct SurfaceOptions {
    int32_t connectivity = 6;           ///< 6 or 26 (DESIGN §5)
    Diagonal diagonal = Diagonal::parallel;
    int64_t max_vertices = 2'000'000;   ///< more vertices → InvalidInput
};

/// Builds the voxel-face surface of `mask` (object voxels = 1; the mask must have a background
/// margin of one voxel, as extract_object gives).
///
/// Non-manifold spots are split consistently with the connectivity. Where four voxels meet
/// along an edge and only two diagonally opposite ones are object voxels, the four faces at
/// that edge are paired by object voxel (6: the voxels are not adjacent, the surface wraps each
/// of them) or by background voxel (26: the voxels are adjacent, the surface bridges them).
/// Each lattice point then gets one vertex per closed cycle of faces around it, so every
/// vertex has a single disk of faces. A split is consistent when the cycles separate the eight
/// voxels around the point into exactly (object components + background components) regions,
/// counted with the object's connectivity and the background's complementary one. Where not
/// (6: background voxels meeting only at a corner, a tunnel through the object; 26: object
/// voxels meeting only at a corner, a pinch), the surface cannot be a 2-manifold with the
/// object's topology, and the object fails.
///
/// Vertices are in lattice order (z, then y, then x; split copies consecutively); physical
/// positions are the voxel corners. Faces are counter-clockwise seen from outside in physical
/// space (reversed when the direction matrix has a negative determinant).
/// \throws engine::TopologyError for inconsistent spots (count and first position named),
///         engine::InvalidInput if the mask touches its border or the vertex limit is exceeded.
[[nodiscard]] engine::Surface build_surface(const engine::VoxelMask& mask,
                                            const SurfaceOptions& options = {});

}  // namespace voxsphere::stages
