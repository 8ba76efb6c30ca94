#pragma once
/// SPHARM-PDM's coefficient file (`.coef`, NIRALUser/SPHARM-PDM's
/// SphericalHarmonicCoefficientFileWriter/Reader): the count, then one {x, y, z} triple per
/// basis function in SPHARM-PDM's order (stages/spharm_pdm.h), as text:
///   { 169,{40.594449, 65.404967, 67.877145},
///   {-1.734026, -7.079816, -4.520755},
///   ...}
#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace voxsphere::io {

/// Writes `coefficients` (#C×3, C = (N+1)², in the file's order) to `path`. SPHARM-PDM writes
/// six decimals; we write fifteen (its reader, fscanf's %lf, reads any number of digits), so
/// that the file carries the expansion to double precision.
/// \throws engine::InvalidInput if the size is not (N+1)²×3, engine::IoError if the file cannot
///         be written.
void write_spharm_coef(const std::string& path, std::span<const double> coefficients);

struct SpharmCoef {
    int32_t degree = 0;
    std::vector<double> coefficients;  ///< (degree+1)²×3, in the file's order
};

/// Reads a `.coef` file (whitespace anywhere between the tokens, as SPHARM-PDM's reader allows).
/// \throws engine::IoError naming the file and the reason: missing, a malformed header or
///         triple, fewer triples than the count, text after the closing brace, or a count that
///         is not (N+1)².
[[nodiscard]] SpharmCoef read_spharm_coef(const std::string& path);

}  // namespace voxsphere::io
