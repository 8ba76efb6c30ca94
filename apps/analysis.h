#pragma once
/// The store's similarity search and group statistics as functions: the query and stats
/// commands print them, the Python binding (python/module.cpp) returns them.
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "io/store.h"
#include "stages/descriptor_space.h"
#include "stages/reconstruct.h"
#include "stages/refine_alignment.h"
#include "stages/search.h"

namespace voxsphere::apps {

/// The metric of `name` (l2, cosine). \throws engine::InvalidInput naming the choices.
[[nodiscard]] stages::Metric parse_metric(const std::string& name);

/// The descriptor of object `label` of `image` (named `input` in messages) under the store's
/// own config (same degrees and normalization as its rows): label 0 with input.binary, −1 the
/// image's only label. \throws engine::InvalidInput (descriptors disabled, no such label, several
/// labels and none chosen, the object failed: "<input>: label L: failed in <stage>: <reason>").
[[nodiscard]] std::vector<float> image_descriptor(const engine::LabelImage& image, int64_t label,
                                                  const io::StoreReader& store,
                                                  const std::string& path,
                                                  const std::string& input);

/// image_descriptor's whole record (descriptors, normalized coefficients, …), same throws.
[[nodiscard]] engine::ObjectRecord image_record(const engine::LabelImage& image, int64_t label,
                                                const io::StoreReader& store,
                                                const std::string& path,
                                                const std::string& input);

/// The descriptor matrix of the store at `path` (rows: its index rows).
/// \throws engine::InvalidInput if the store has none (descriptors.enabled = false).
[[nodiscard]] std::unique_ptr<io::DescriptorMatrixReader> open_descriptors(
    const std::string& path, const io::StoreReader& store);

/// The descriptor row of the stored object `id`.
/// \throws engine::InvalidInput if there is no such object or it has no descriptors (a failure).
[[nodiscard]] std::vector<float> stored_descriptor(const std::string& path,
                                                   const io::StoreReader& store,
                                                   const io::DescriptorMatrixReader& matrix,
                                                   const std::string& id);

/// \throws engine::InvalidInput if `query` (named `query_name`) is not of the matrix's dimension.
void check_dimension(std::span<const float> query, const std::string& query_name,
                     const io::DescriptorMatrixReader& matrix);

/// The exact k nearest rows of the matrix to `query` (stages::exact_knn), nearest first; `query`
/// may hold several queries of the matrix's dimension, the distance of a row being the minimum
/// over them (stages::exact_knn_min).
[[nodiscard]] std::vector<stages::Neighbor> exact_neighbors(
    const io::DescriptorMatrixReader& matrix, std::span<const float> query, int32_t k,
    stages::Metric metric);

/// How a store's descriptors are compared: their kind (from the store's config; stores written
/// before `aligned` existed are singular_values or energies) and the sign patterns searched.
struct SearchSpace {
    stages::DescriptorOptions options;
    std::vector<int32_t> patterns;  ///< sign patterns (stages/descriptor_space.h); {0}: plain
};
/// \param mirror allow reflections (8 patterns for aligned descriptors instead of 4).
/// \throws engine::ConfigError if the stored config does not parse.
[[nodiscard]] SearchSpace search_space(const io::StoreReader& store, const std::string& path,
                                       bool mirror);

/// The exact k nearest rows to `query` under the space's distance (the minimum over its sign
/// patterns), nearest first; Neighbor::query indexes space.patterns.
[[nodiscard]] std::vector<stages::Neighbor> space_neighbors(
    const io::DescriptorMatrixReader& matrix, std::span<const float> query, int32_t k,
    stages::Metric metric, const SearchSpace& space);

/// The parts of each hit's distance (stages::explain_distance of the hit's row and the query
/// transformed by the hit's pattern), in the order of `found`.
[[nodiscard]] std::vector<stages::DistanceParts> explain_neighbors(
    const io::DescriptorMatrixReader& matrix, std::span<const float> query,
    const std::vector<stages::Neighbor>& found, const SearchSpace& space);

/// The aligned coefficients of a done object for stages::refined_distance: its normalized
/// coefficients × shape_scale / size, degrees 0..degree ((degree+1)²×3; zeros above the fitted
/// degree). \throws engine::InvalidInput if the object has no normalized coefficients.
[[nodiscard]] std::vector<double> refine_coefficients(const engine::ObjectRecord& record,
                                                      int32_t degree);

/// Re-ranks the hits of an aligned search by the refined distance: √(head² + refined²) with
/// head the size and shape dimensions of query and row, refined the coefficient distance of
/// stages::refined_distance over the space's sign patterns. Nearest first (ties by row);
/// Neighbor::query keeps the pattern of the unrefined distance.
/// \throws engine::InvalidInput if the store's kind is not aligned.
[[nodiscard]] std::vector<stages::Neighbor> refine_neighbors(
    const io::StoreReader& store, const io::DescriptorMatrixReader& matrix,
    std::span<const float> query, const std::vector<double>& query_coefficients,
    std::vector<stages::Neighbor> found, const SearchSpace& space,
    const stages::RefineOptions& options);

/// The mean shape of one group of a store's done objects.
struct GroupMean {
    std::string group;                 ///< the group's value of the group-by column
    std::vector<std::string> ids;      ///< its objects, in index order
    int32_t degree = 0;                ///< the lowest fitted degree in the group
    std::vector<double> coefficients;  ///< mean normalized coefficients, (degree+1)²×3
    stages::Reconstruction mean;       ///< their reconstruction on the icosphere
};

/// Mean normalized coefficients per group of `group_by` (label, source, method, or a manifest
/// column) and their reconstructions on the icosphere of `level` (−1: the store's
/// sh.reconstruction_level), groups in sorted order.
/// \throws engine::InvalidInput if no done object has normalized coefficients or an object
/// lacks the column.
[[nodiscard]] std::vector<GroupMean> group_means(const io::StoreReader& store,
                                                 const std::string& path,
                                                 const std::string& group_by, int32_t level);

}  // namespace voxsphere::apps
