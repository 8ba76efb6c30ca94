#pragma once
/// Reading and writing voxel images (ITK inside io/*.cpp only; DESIGN §8).
#include <cstdint>
#include <string>

#include "engine/image.h"

namespace voxsphere::io {

struct ReadOptions {
    /// Refuse images with more voxels than this before allocating (0 = no limit).
    int64_t max_voxels = 0;
};

/// Reads a 3D integer image: NIfTI (.nii, .nii.gz), NRRD (.nrrd, .nhdr), MetaImage (.mha, .mhd),
/// MINC2 (.mnc), TIFF stacks (.tif, .tiff), FreeSurfer MGH (.mgh, .mgz). Spacing, origin and
/// direction are kept (TIFF without spacing gets 1).
/// Floating-point images are accepted only if every voxel is an integer value.
/// \throws engine::IoError for missing/unreadable/truncated files or unknown formats,
///         engine::InvalidInput for non-integer values, 2D or 4D+ images, NaN, zero or
///         negative spacing, or too many voxels. Messages start with the path.
[[nodiscard]] engine::LabelImage read_label_image(const std::string& path,
                                                  const ReadOptions& options = {});

/// Element types of label_image_from_values.
enum class ValueType { u8, i8, u16, i16, u32, i32, u64, i64, f32, f64 };

/// A label image of `frame` from a caller's voxel values (#voxels of `type`, x fastest, as
/// read_label_image gives them), with the checks read_label_image applies to a file: the frame
/// (positive sizes, finite positive spacing, options.max_voxels) and the values (floating-point
/// ones only if integer, all within int32). The origin and direction must be finite. `where`
/// names the values in messages, as a path does for a file.
/// 	hrows engine::InvalidInput with read_label_image's messages, `where` in place of the path.
[[nodiscard]] engine::LabelImage label_image_from_values(const void* values, ValueType type,
                                                         const engine::ImageFrame& frame,
                                                         const std::string& where,
                                                         const ReadOptions& options = {});

/// Writes a label image (format from the extension: .nii, .nii.gz, .nrrd, .nhdr, .mha, .mhd),
/// as uint8 when all values fit, else int16 or int32.
/// \throws engine::IoError if the file cannot be written.
void write_label_image(const engine::LabelImage& image, const std::string& path);

/// Object id of a file (DESIGN §5): its name without directories and extensions
/// (`/a/case01.nii.gz` → `case01`).
[[nodiscard]] std::string file_stem(const std::string& path);

}  // namespace voxsphere::io
