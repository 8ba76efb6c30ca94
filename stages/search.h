#pragma once
/// Exact k-nearest-neighbour search over a descriptor matrix streamed in row blocks (summary §5:
/// the objects of a large database most like a given one).
#include <cstdint>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace voxsphere::stages {

enum class Metric {
    l2,      ///< ‖x − q‖
    cosine,  ///< 1 − x·q/(‖x‖‖q‖) (1 when either is zero)
};
[[nodiscard]] std::optional<Metric> metric_from_string(const std::string& s);

struct Neighbor {
    int64_t row = -1;
    double distance = 0.0;
};

/// Fills out (count × dim floats, row-major) with rows [first, first + count) of the matrix.
using RowBlockReader = std::function<void(int64_t first, int64_t count, float* out)>;

struct SearchOptions {
    int32_t k = 10;
    Metric metric = Metric::l2;
    int64_t block_rows = 65536;  ///< rows read and scanned at a time (memory: 2 blocks)
};

/// The k rows nearest to `query` (dim floats) among rows [0, rows) of a rows × dim matrix read
/// block by block through `read`: the next block is read (on one thread: `read` need not be
/// thread-safe) while the current one is scanned by TBB tasks. Rows with a NaN (objects without
/// descriptors) are skipped. Nearest first; ties by row; fewer than k if fewer rows qualify.
/// \throws engine::InvalidInput for k < 1, dim < 1, a query of the wrong size or with NaN;
///         whatever `read` throws.
[[nodiscard]] std::vector<Neighbor> exact_knn(int64_t rows, int64_t dim,
                                              const RowBlockReader& read,
                                              std::span<const float> query,
                                              const SearchOptions& options);

}  // namespace voxsphere::stages
