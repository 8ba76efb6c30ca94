#include <algorithm>
#include <cmath>

#include "apps/analysis.h"
#include "engine/errors.h"
#include "stages/descriptor_space.h"
#include "stages/sh_fit.h"
#include "stages/shape_descriptors.h"

namespace voxsphere::apps {

std::vector<double> refine_coefficients(const engine::ObjectRecord& record, int32_t degree) {
    const auto fitted = static_cast<size_t>(stages::sh_count(std::max(record.sh_degree, 0)));
    if (record.normalized_coefficients.size() != 3 * fitted || record.sh_degree < 1)
        throw engine::InvalidInput("object '" + record.id +
                                   "' has no normalized coefficients to refine");
    const double f = record.shape_scale / stages::volume_size(record.extract.voxel_volume);
    std::vector<double> out(3 * static_cast<size_t>(stages::sh_count(degree)), 0.0);
    const size_t rows = std::min(out.size(), record.normalized_coefficients.size());
    for (size_t i = 3; i < rows; ++i) out[i] = f * record.normalized_coefficients[i];
    return out;
}

std::vector<stages::Neighbor> refine_neighbors(const io::StoreReader& store,
                                               const io::DescriptorMatrixReader& matrix,
                                               std::span<const float> query,
                                               const std::vector<double>& query_coefficients,
                                               std::vector<stages::Neighbor> found,
                                               const SearchSpace& space,
                                               const stages::RefineOptions& options) {
    if (space.options.kind != stages::DescriptorKind::aligned)
        throw engine::InvalidInput("--refine: for descriptors.kind = aligned (the store's is " +
                                   std::string(stages::descriptor_kind_name(space.options.kind)) +
                                   ")");
    const stages::RotationGrid grid(options);
    const auto parts = stages::descriptor_parts(space.options);
    std::vector<float> row(static_cast<size_t>(matrix.dimension()));
    for (auto& n : found) {
        matrix.read(n.row, 1, row.data());
        double head = 0.0;  // size and shape: the same under every pattern
        for (size_t j = 0; j < row.size(); ++j)
            if (parts[j] == stages::DistancePart::size || parts[j] == stages::DistancePart::shape) {
                const double d = static_cast<double>(query[j]) - row[j];
                head += d * d;
            }
        const auto& id = store.index()[static_cast<size_t>(n.row)].id;
        const auto b = refine_coefficients(store.read_object(id), options.degree);
        const double r = stages::refined_distance(grid, query_coefficients, b, space.patterns);
        n.distance = std::sqrt(head + r * r);
    }
    std::sort(found.begin(), found.end(), [](const stages::Neighbor& a, const stages::Neighbor& b) {
        return a.distance < b.distance || (a.distance == b.distance && a.row < b.row);
    });
    return found;
}

}  // namespace voxsphere::apps
