#pragma once
/// The stages of one object in order (DESIGN §2): extract → repair (unless repair.mode=off;
/// stages/repair.h) → surface → topology → poles →
/// latitude → longitude → metrics → sh_fit → reconstruction errors; with
/// param.method=starshaped, kernel → radial replace poles → latitude → longitude. No files, no threads
/// (beyond the stages' own parallel loops), no HDF5: the engine calls this per object.
#include <cstdint>

#include "engine/config.h"
#include "engine/image.h"
#include "engine/object_record.h"
#include "stages/extract.h"

namespace voxsphere::stages {

/// Runs every stage on the object `label` of `image` (0 = all non-zero voxels) and fills
/// `record` (identity fields are left as they are). Each stage's time and memory is appended to
/// record.timings; record.failed_stage names the stage running when an exception escapes.
/// \throws whatever a stage throws (engine::InvalidInput, TopologyError, NumericalError).
/// \param box where the label is (from label_boxes), or null to scan the whole image.
void run_pipeline(const engine::LabelImage& image, int64_t label, const engine::Config& config,
                  engine::ObjectRecord& record, const LabelBox* box = nullptr);

/// The last check of a record before it may be `done` (issue #11): every sphere point is a
/// finite unit vector, theta/phi, the coefficients, the map metrics, the descriptors and the
/// reconstruction errors are finite (NaN marks "not computed" only where no value was made).
/// \throws engine::NumericalError naming the first offending array and index.
void check_record_finite(const engine::ObjectRecord& record);

/// The star-shaped parameterization (thesis §3.1, Paper I) of an object whose surface passed
/// topology: the kernel of `mask` (stage "kernel": record.kernel, record.kernel_runs, filled
/// either way), then the radial projection from the kernel's barycentre (stage "radial":
/// record.sphere, theta, phi, metrics; record.kernel.radial_flips counts its flips, which are
/// not an error here) and record.method = "starshaped".
/// \returns false, leaving the sphere map untouched, when the kernel is empty (not star-shaped):
/// `auto` can then fall through to another method.
[[nodiscard]] bool try_starshaped(const engine::VoxelMask& mask, const engine::Config& config,
                                  engine::ObjectRecord& record);

}  // namespace voxsphere::stages
