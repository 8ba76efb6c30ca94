#pragma once
/// One object's index row as JSON (`inspect --json`, the report's table): shared by the inspect
/// and report commands so that both name the fields alike.
#include <nlohmann/json.hpp>
#include <vector>

#include "io/store.h"

namespace voxsphere::apps {

/// The --json fields of DESIGN §5: identity, status, counts, every §6 metric by name (with
/// `stretch_l2`, `stretch_linf`), the reconstruction errors per degree
/// (`reconstruction_rms_voxels_L<d>`, `heldback_rms_voxels_L<d>`, …) and `stage_seconds`.
/// Non-finite numbers become null, and so do figures an older store does not have.
[[nodiscard]] nlohmann::json row_json(const io::IndexRow& r,
                                      const std::vector<engine::StageTiming>& timings);

/// A non-finite number as null.
[[nodiscard]] nlohmann::json json_number(double v);

/// The map metrics of DESIGN §6 into `j` under their --json names (flips, spherical_area_sum,
/// area_distortion, area_ratio_min/max/outside, length_distortion, surface_area, stretch_l2,
/// stretch_linf).
void put_map_metrics(nlohmann::json& j, const engine::MapMetrics& m);

}  // namespace voxsphere::apps
