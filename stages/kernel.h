#pragma once
/// Kernel of a digital object by half-space intersection (thesis §2.1, §3.1: Theorem 1,
/// Algorithm 2). The kernel ker(S) is the set of points from which every line meets S in an
/// interval; S is star-shaped when it is not empty. The kernel and star-shapedness are affine
/// invariants, so everything here works in voxel index space (anisotropic spacing and the
/// direction matrix change nothing but the normal estimates' weighting).
#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "engine/image.h"

namespace voxsphere::stages {

struct KernelOptions {
    /// Seed of the random order of the half-spaces (std::mt19937_64 + std::shuffle).
    uint64_t seed = 1;
    /// Normal estimator: the inward normal at a boundary voxel s is the direction of
    /// Σ (q − s) over the object voxels q with ‖q − s‖ ≤ normal_radius (the first moment of
    /// the mask in a ball, i.e. the gradient of the mask smoothed with a ball filter).
    int32_t normal_radius = 3;
    /// The half-space of boundary voxel s with unit inward normal n holds the voxel centres x
    /// with n·(x − s) ≥ −tolerance (voxels). 0.5 puts the plane on the outer side of s's
    /// centre by half a voxel, which absorbs most of the normal estimates' error on convex
    /// surfaces; axis-aligned planes (box faces) stay exact.
    double tolerance = 0.5;
    /// Early test of Alg. 2: half-spaces that contain every boundary voxel are dropped before
    /// they are applied to the candidates. Off by default: applying a half-space to the run/tile
    /// candidates costs less than the test (benchmarks/kernel_bench: 1.29 s with, 0.96 s without
    /// on a ball with 152k boundary voxels; 0.68 s vs 0.44 s on a bumpy blob). Same kernel.
    bool early_test = false;
    /// Convergence criterion: stop after this many consecutive half-spaces that removed no
    /// candidate (0 = apply every half-space: the exact intersection).
    int64_t patience = 0;
};

struct KernelResult {
    bool star_shaped = false;
    int64_t voxels = 0;  ///< kernel voxels
    /// Kernel as runs along the first index: #R×4 (i_first, i_last, j, k), voxel indices of
    /// the source image (mask index + index_offset), sorted by (k, j, i).
    std::vector<int32_t> runs;
    std::array<double, 3> centre_index{};  ///< barycentre (mean voxel index, source image)
    std::array<double, 3> centre{};        ///< the barycentre in physical coordinates
    int64_t boundary_voxels = 0;       ///< |∂S|: voxels with a face neighbour in the background
    int64_t zero_normals = 0;          ///< boundary voxels whose estimated normal vanished
    int64_t half_spaces = 0;           ///< |H| = boundary voxels with a normal
    int64_t early_removed = 0;         ///< half-spaces dropped by the early test
    int64_t applied = 0;               ///< half-spaces applied to the candidates
    int64_t removing = 0;              ///< of those, half-spaces that removed a candidate
    bool stopped_by_patience = false;  ///< the convergence criterion ended the loop
};

/// Kernel of the object `mask` (1 = object) by Alg. 2: boundary voxels ∂S, inward normals
/// (KernelOptions::normal_radius), half-spaces in seeded random order, the early test against
/// ∂S, removal of the candidates (initially all of S) outside each half-space; stops when the
/// candidates are exhausted (not star-shaped), the patience criterion fires, or H is done.
/// Deterministic: the result depends only on the mask and the options (single-threaded).
/// \throws engine::InvalidInput if the mask is empty or its data size disagrees with its frame.
[[nodiscard]] KernelResult compute_kernel(const engine::VoxelMask& mask,
                                          const KernelOptions& options = {});

/// The voxels of kernel runs (#R×4, as KernelResult::runs) as a list #K×3 (i, j, k).
[[nodiscard]] std::vector<int32_t> kernel_voxel_list(std::span<const int32_t> runs);

}  // namespace voxsphere::stages
