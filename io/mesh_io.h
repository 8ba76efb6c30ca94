#pragma once
/// Mesh files for export (DESIGN §4): PLY (binary little-endian) and OBJ.
#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace voxsphere::io {

enum class MeshFormat { ply, obj };

/// Parses "ply" or "obj". \throws engine::InvalidInput otherwise.
[[nodiscard]] MeshFormat parse_mesh_format(const std::string& name);

/// Writes #V×3 vertices and #F×3 triangles (0-based; OBJ gets 1-based indices), optional
/// per-vertex scalar as a PLY property "quality" (ignored for OBJ).
/// \throws engine::IoError if the file cannot be written completely.
void write_mesh(const std::string& path, MeshFormat format, std::span<const double> vertices,
                std::span<const int32_t> triangles);

/// Writes SH coefficients ((degree+1)²×3, row l²+l+m) as CSV `l,m,x,y,z` (17 digits).
/// \throws engine::IoError if the file cannot be written.
void write_coefficients_csv(const std::string& path, std::span<const double> coefficients,
                            int32_t degree);

struct MeshData {
    std::vector<double> vertices;
    std::vector<int32_t> triangles;
};

/// Reads back a PLY or OBJ written by write_mesh (and ASCII PLY / plain OBJ from other tools).
/// \throws engine::IoError on unreadable or malformed files.
[[nodiscard]] MeshData read_mesh(const std::string& path);

}  // namespace voxsphere::io
