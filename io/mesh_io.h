#pragma once
/// Mesh files for export (DESIGN §4): PLY (binary little-endian), OBJ and legacy VTK PolyData
/// (ASCII; what SPHARM-PDM, 3D Slicer and ParaView read and write).
#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace voxsphere::io {

enum class MeshFormat { ply, obj, vtk };

/// Parses "ply", "obj" or "vtk". \throws engine::InvalidInput otherwise.
[[nodiscard]] MeshFormat parse_mesh_format(const std::string& name);

/// Writes #V×3 vertices and #F×3 triangles (0-based; OBJ gets 1-based indices). VTK: the legacy
/// format 4.2, ASCII PolyData, POINTS as double with 17 significant digits (an exact round trip)
/// and one POLYGONS cell per triangle.
/// \throws engine::IoError if the file cannot be written completely.
void write_mesh(const std::string& path, MeshFormat format, std::span<const double> vertices,
                std::span<const int32_t> triangles);

/// A named value per vertex.
struct PointArray {
    std::string name;
    std::vector<double> values;  ///< #V
};

/// write_mesh's legacy VTK with `arrays` after the cells as POINT_DATA: one FIELD of 1-component
/// double arrays (as vtkPolyDataWriter writes arrays added with AddArray; names without spaces).
/// \throws engine::InvalidInput if an array's length is not #V or its name is empty or has
///         white space, engine::IoError if the file cannot be written completely.
void write_vtk_with_point_data(const std::string& path, std::span<const double> vertices,
                               std::span<const int32_t> triangles,
                               std::span<const PointArray> arrays);

/// Writes SH coefficients ((degree+1)²×3, row l²+l+m) as CSV `l,m,x,y,z` (17 digits).
/// \throws engine::IoError if the file cannot be written.
void write_coefficients_csv(const std::string& path, std::span<const double> coefficients,
                            int32_t degree);

struct MeshData {
    std::vector<double> vertices;
    std::vector<int32_t> triangles;
};

/// Reads back a PLY, OBJ or VTK written by write_mesh, and ASCII PLY, plain OBJ and ASCII legacy
/// VTK PolyData of other tools (file versions up to 4.2 and 5.1's OFFSETS/CONNECTIVITY cells;
/// polygons become triangle fans; VERTICES and LINES are skipped, TRIANGLE_STRIPS refused).
/// \throws engine::IoError on unreadable or malformed files.
[[nodiscard]] MeshData read_mesh(const std::string& path);

}  // namespace voxsphere::io
