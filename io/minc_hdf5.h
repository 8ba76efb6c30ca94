#pragma once
/// Private fallback of io/image_io.cpp: reads a MINC2 (.mnc, HDF5) label volume directly with
/// the HDF5 C API, for files that ITK's MINCImageIO refuses (the CoBrALab atlases).
#include <string>

#include "engine/image.h"
#include "io/image_io.h"

namespace voxsphere::io::detail {

/// True if the file starts with the HDF5 signature (MINC2 rather than MINC1/NetCDF).
[[nodiscard]] bool is_hdf5_file(const std::string& path);

/// Reads `/minc-2.0/image/0/image` with its `dimorder`, and step/start/direction_cosines of
/// `/minc-2.0/dimensions/{x,y,z}space`. Image axes are xspace, yspace, zspace (x fastest);
/// MINC's world frame (RAS) is returned in ITK's LPS convention.
/// \throws engine::IoError (not an HDF5/MINC2 file, read failure), engine::InvalidInput
///         (not 3D, non-integer values, bad spacing, too many voxels).
[[nodiscard]] engine::LabelImage read_minc_hdf5(const std::string& path,
                                                const ReadOptions& options);

}  // namespace voxsphere::io::detail
