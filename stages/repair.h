#pragma once
/// `repair` (issue #9): topology correction of an object's voxel mask so that it becomes a
/// topological ball (one component, no handle, no cavity: its voxel-face surface is genus 0)
/// under the digital topology (6,26) (object 6-connected, background 26) or (26,6).
///
/// Method: topology-preserving region growing by simple points, as in Kriegeskorte & Goebel
/// 2001 (NeuroImage 14:329) and the foreground/background symmetry of Han et al. 2002 (GTCA,
/// IEEE TMI 21:109):
/// - `cut`: a ball grows inside the object from its deepest voxel, adding only voxels that are
///   simple for it, deepest first (chamfer 3-4-5 distance to the background, a bucket queue,
///   FIFO within a bucket). Thin handles are reached last from both sides; the object voxels the
///   ball could never take are removed. Only object voxels are removed.
/// - `fill`: the same for the background, grown from a shell around the bounding box, farthest
///   from the object first. Background voxels it never takes (membranes across the narrowest
///   section of each tunnel, and cavities) are added. Only background voxels are added.
/// - `minimal`: both are computed; their changed voxels are split into 26-connected pieces (one
///   per defect in the usual case) and applied greedily, smallest first, each piece only if it
///   removes a defect (its exact change of the Euler characteristic, summed voxel by voxel from
///   the 3×3×3 neighbourhoods, is +1 while handles remain, or −1 while cavities remain), until
///   none remains; up to three rounds on the result, and if a defect is still left (pieces
///   that were not one defect each), `cut` is run on the result (always a ball).
///   When the result changes more than RepairOptions::alternatives_above of the voxels, `fill`
///   and `cut` alone are computed too and the one with the fewest changes is kept.
/// Afterwards surface pinches (surface_pinches) are removed by simple points, and every changed
/// voxel that a simple point can give back without a new pinch is given back (give_back), until
/// none is left: after `minimal` the pieces of the two growths overlap in what they achieve.
/// Guarantee: the result is a topological ball (simple-point growth never changes topology:
/// Bertrand & Malandain 1994), changed voxels are on one side only for fill and cut, and every
/// changed voxel (of every mode, after the give-back) is non-simple for the result: giving back any single one of them
/// would create a defect again (inclusion-minimal voxel by voxel), except the few voxels changed
/// afterwards to remove surface pinches (surface_pinches; giving one back brings a pinch back). It is not a global minimum
/// cut (that problem is NP-hard in general); on a handle or tunnel whose narrowest section is
/// one voxel (or a straight cross-section), that section is what is changed (tests).
/// A mask that is already a ball is returned unchanged, bit for bit, unless its voxel-face
/// surface has a pinch (surface_pinches > 0: a ball that the surface stage would refuse); then
/// only the pinches are removed by simple points and the give-back runs (mode "pinch"; one
/// voxel on each of the 8 such objects of ../shared/data).
/// Simple points: Bertrand & Malandain's topological numbers in the 3×3×3 neighbourhood,
/// T6(x,X) on N18 and T̄26 for (6,26), T26 and T̄6 on N18 for (26,6), by bitmask flooding.
/// Written by hand: no Debian library offers digital-topology simple points (ITK has none).
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "engine/image.h"
#include "engine/object_record.h"

namespace voxsphere::stages {

enum class RepairMode { off, fill, cut, minimal };
[[nodiscard]] std::optional<RepairMode> repair_mode_from_string(std::string_view s);
[[nodiscard]] const char* to_string(RepairMode mode);

/// Betti numbers of a voxel object under the given connectivity (the background uses the other).
struct VoxelTopology {
    int64_t voxels = 0;
    int64_t euler = 0;        ///< χ = components − handles + cavities
    int64_t components = 0;   ///< object components
    int64_t cavities = 0;     ///< background components not reaching the mask's border
    int64_t handles = 0;      ///< first Betti number (total genus of the boundary surfaces)
    int64_t pinches = 0;      ///< 2×2×2 blocks the voxel-face surface cannot make manifold
                              ///< (as surface_pinches counts them)
    [[nodiscard]] bool is_ball() const {
        return components == 1 && cavities == 0 && handles == 0;
    }
};

/// Euler characteristic and Betti numbers of `mask` (its border voxels must be background).
/// \param connectivity 6 or 26.
[[nodiscard]] VoxelTopology voxel_topology(const engine::VoxelMask& mask, int32_t connectivity);

/// Whether the centre of a 3×3×3 neighbourhood is simple for the set: adding it to (or removing
/// it from) the set changes neither the set's nor its complement's topology.
/// \param neighbourhood bit (dx+1) + 3(dy+1) + 9(dz+1) set when that voxel is in the set (the
///        centre bit, 13, is ignored). \param connectivity of the set, 6 or 26.
[[nodiscard]] bool is_simple(uint32_t neighbourhood, int32_t connectivity);

/// Change of the Euler characteristic (under `connectivity`) when the centre of the 3×3×3
/// neighbourhood is added to the set (removing it changes χ by the negative).
[[nodiscard]] int32_t euler_change(uint32_t neighbourhood, int32_t connectivity);

/// 2×2×2 blocks where the voxel-face surface of `mask` cannot be a manifold although the
/// digital topology is fine: under (6,26) exactly two background voxels at opposite corners,
/// under (26,6) exactly two object voxels at opposite corners (stages/surface.cpp refuses them).
/// The repair removes them from what it changes by simple points.
[[nodiscard]] int64_t surface_pinches(const engine::VoxelMask& mask, int32_t connectivity);

struct RepairOptions {
    RepairMode mode = RepairMode::minimal;
    int32_t connectivity = 6;  ///< of the object; the background has the other
    /// Afterwards, give back every changed voxel whose change is not needed (simple for the
    /// result, no new pinch), until none is left (repair.cpp give_back).
    bool give_back = true;
    /// `minimal` only: when its result changes more than this fraction of the voxels, `fill`
    /// and `cut` alone are computed too and the result with the fewest changed voxels is kept
    /// (its mode is then "fill" or "cut"). The pipeline passes repair.alternatives_above.
    double alternatives_above = 0.05;
    /// Among those alternatives: `minimal` after single-voxel moves (voxels that remove handles
    /// by themselves, two or more first: junctions; repair.cpp single_voxel_moves; mode
    /// "single-voxel+minimal"). repair.single_voxel_moves.
    bool single_voxel_moves = true;
};

struct RepairResult {
    engine::VoxelMask mask;        ///< the repaired mask (same frame; unchanged if a ball)
    engine::RepairReport report;   ///< figures (seconds left 0: the pipeline times the stage)
    /// Changed voxels #C×4: (i, j, k, +1 added | −1 removed), i, j, k source image indices
    /// (mask index + index_offset), in increasing linear order of the mask.
    std::vector<int32_t> changes;
};

/// Repairs `mask` into a topological ball (see the header comment).
/// \throws engine::InvalidInput if the mask has no voxel or more than one component, or a
///         voxel on its border.
[[nodiscard]] RepairResult repair_topology(const engine::VoxelMask& mask,
                                           const RepairOptions& options = {});

/// The mask's voxels as runs #R×4 (i_first, i_last, j, k) of source image indices (the format
/// of kernel runs; stages/kernel.h kernel_voxel_list reads them back).
[[nodiscard]] std::vector<int32_t> mask_runs(const engine::VoxelMask& mask);

}  // namespace voxsphere::stages
