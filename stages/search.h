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
    int32_t query = 0;  ///< which of several queries gave the distance (exact_knn_min)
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

/// exact_knn for a set of queries (count × dim, row-major: the transformed queries T_S q of the
/// sign patterns of stages/descriptor_space.h): the distance of a row is the minimum over the
/// queries, and Neighbor::query the first query that attains it. The matrix is read once.
/// \throws engine::InvalidInput as exact_knn, or for no queries / a size not a multiple of dim.
[[nodiscard]] std::vector<Neighbor> exact_knn_min(int64_t rows, int64_t dim,
                                                  const RowBlockReader& read,
                                                  std::span<const float> queries,
                                                  const SearchOptions& options);

/// Merges several nearest-first lists of the same rows (one per transformed query, their
/// Neighbor::query set by the caller) into the k nearest distinct rows, each at its smallest
/// distance: exact when each list holds its query's k nearest.
[[nodiscard]] std::vector<Neighbor> merge_neighbors(std::vector<Neighbor> all, int32_t k);

}  // namespace voxsphere::stages
