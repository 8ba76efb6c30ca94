#pragma once
/// The geometry of a descriptor vector for search: which part of the shape each dimension
/// describes (for `query --explain`), and the sign patterns of the aligned frame, the isometries
/// T_S of descriptor space under which two aligned descriptors describe the same shape (the
/// search distance is min over S of ‖T_S q − x‖).
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "stages/descriptors.h"

namespace voxsphere::stages {

/// What a dimension of a descriptor describes.
enum class DistancePart : uint8_t {
    size = 0,          ///< ln size
    shape = 1,         ///< the whole-shape numbers (volume, area, vertex covariance)
    low_degrees = 2,   ///< SH degrees 1..kLowDegreeMax
    high_degrees = 3,  ///< SH degrees above kLowDegreeMax
};
inline constexpr int kDistanceParts = 4;
inline constexpr int32_t kLowDegreeMax = 2;
[[nodiscard]] const char* distance_part_name(DistancePart part);

/// The part of each of the descriptor_dimension(options) dimensions.
[[nodiscard]] std::vector<DistancePart> descriptor_parts(const DescriptorOptions& options);

/// The sign patterns the search minimizes over: pattern p is S = diag(s0, s1, s2) with s_k = −1
/// when bit k of p is set. For `aligned`: the 4 rotations (det S = +1: p = 0, 3, 5, 6), or all 8
/// with `mirror` (reflections: a left/right partner); every other kind is invariant under them
/// and has the identity only (p = 0).
[[nodiscard]] std::vector<int32_t> sign_patterns(const DescriptorOptions& options, bool mirror);

/// "diag(+1,-1,-1)" for pattern p.
[[nodiscard]] std::string pattern_name(int32_t pattern);

/// The diagonal of T_S (±1 per dimension) for an aligned descriptor: S applied to the object and
/// to its parameter space (so that the degree-1 part stays diagonal). The store's real SH
/// (stages/sh_fit.h: cos mφ for m > 0, sin |m|φ for m < 0) change sign under x → −x as (−1)^m
/// (m ≥ 0) and (−1)^(|m|+1) (m < 0), under y → −y as −1 for m < 0, under z → −z as (−1)^(l+|m|);
/// the coordinate k of the object changes sign with s_k. Size and shape dimensions keep theirs.
/// For other kinds: all +1. \throws engine::InvalidInput for a pattern outside 0..7.
[[nodiscard]] std::vector<float> pattern_factors(const DescriptorOptions& options,
                                                 int32_t pattern);

/// The factors (±1, (degree+1)²×3 row-major) of S applied to the object and its parameter space
/// on an expansion's coefficients: the parities above times s_k of column k.
/// \throws engine::InvalidInput for a pattern outside 0..7 or degree < 0.
[[nodiscard]] std::vector<double> coefficient_pattern_factors(int32_t degree, int32_t pattern);

/// The transformed queries T_S q for the given patterns, patterns.size() × D row-major.
/// \throws engine::InvalidInput if the query is not of dimension D.
[[nodiscard]] std::vector<float> transformed_queries(std::span<const float> query,
                                                     const DescriptorOptions& options,
                                                     std::span<const int32_t> patterns);

/// The distance ‖q − x‖ split by part: part_j = d_j² / d with d_j² the squared difference over
/// the part's dimensions, so that the parts add up to d (all 0 when d = 0).
struct DistanceParts {
    double part[kDistanceParts]{};
    [[nodiscard]] double total() const;
};
/// \param query the transformed query that gave the distance, \param row the hit's descriptor.
/// \throws engine::InvalidInput if the sizes of query, row and parts differ.
[[nodiscard]] DistanceParts explain_distance(std::span<const float> query,
                                             std::span<const float> row,
                                             std::span<const DistancePart> parts);

}  // namespace voxsphere::stages
