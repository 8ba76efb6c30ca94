#pragma once
/// SPHARM-PDM's file set of one object (docs/spharm-pdm.md).
#include <cstdint>
#include <string>

#include "engine/object_record.h"

namespace voxsphere::apps {

/// Writes, in `dir`, the files SPHARM-PDM writes for one object, under its names:
/// `<id>_surf.vtk` and `<id>_para.vtk` (the surface and its sphere map: same points, same
/// triangles), `<id>_SPHARM.coef` and `<id>_SPHARM.vtk` (the expansion after the parameter's
/// ellipsoid alignment, in SPHARM-PDM's basis, and on its icosahedron subdivided `subdivisions`
/// times), `<id>_SPHARM_ellalign.coef` and `<id>_SPHARM_ellalign.vtk` (also the object
/// aligned); stages/spharm_pdm.h defines each. The two `_SPHARM` meshes carry SPHARM-PDM's point
/// arrays `_paraPhi`, `_paraPhiHalf`, `_paraTheta`, `_paraMix`. Prints each path.
/// \throws engine::InvalidInput (no coefficients, a degenerate ellipsoid, a bad subdivision),
///         engine::IoError.
void export_spharm_pdm(const engine::ObjectRecord& record, const std::string& id,
                       const std::string& dir, int32_t subdivisions);

}  // namespace voxsphere::apps
