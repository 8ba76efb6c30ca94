#pragma once
#include <cstdint>
#include <string>
#include <vector>

namespace voxsphere::apps {

/// One input image, possibly with a label and an id from a manifest.
struct InputFile {
    std::string path;
    int64_t label = -1;  ///< −1: every label (or as --labels/--binary say)
    std::string id;      ///< empty: derived from the file name (DESIGN §5)
    /// The manifest row's other columns as a JSON object (empty outside manifests); stored in
    /// the index table as `metadata`.
    std::string metadata;
};

/// True if the path has an image extension voxsphere reads.
[[nodiscard]] bool is_image_path(const std::string& path);

/// Expands files, folders (recursive, image extensions, sorted) and CSV manifests (header with a
/// `path` column, optional `label` and `id`, any other columns kept as metadata; relative paths
/// are relative to the manifest).
/// \throws engine::IoError for a missing path or an unreadable manifest,
///         engine::InvalidInput for a manifest without a path column, with a bad label, or with
///         an id (or a path and label) given twice.
[[nodiscard]] std::vector<InputFile> expand_inputs(const std::vector<std::string>& args);

}  // namespace voxsphere::apps
