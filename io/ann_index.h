#pragma once
/// Approximate nearest-neighbour index over a descriptor matrix (FAISS IVF-Flat, L2), saved next
/// to a store (`STORE.ivf`) for very large stores; its recall is measured against the exact
/// search (benchmarks/query_bench.cpp, tests/io/ann_index_test.cpp). Only io/ann_index.cpp
/// includes FAISS. Uses the search types of stages/search.h (header-only structs).
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "stages/search.h"

namespace voxsphere::io {

struct IvfOptions {
    int32_t nlist = 1024;        ///< inverted lists (k-means centroids)
    int64_t train_rows = 65536;  ///< rows sampled evenly for k-means (≥ 39·nlist advised)
    int64_t block_rows = 65536;  ///< rows read and added at a time
};

class ApproximateIndex {
public:
    /// Trains on evenly spaced rows and adds every row without NaN (ids = row numbers).
    /// \throws engine::InvalidInput if there are fewer valid rows than nlist.
    [[nodiscard]] static ApproximateIndex build(int64_t rows, int64_t dim,
                                                const stages::RowBlockReader& read,
                                                const IvfOptions& options);
    /// \throws engine::IoError if the file is missing or not an IVF index.
    [[nodiscard]] static ApproximateIndex load(const std::string& path);
    /// \throws engine::IoError.
    void save(const std::string& path) const;

    ApproximateIndex(ApproximateIndex&&) noexcept;
    ApproximateIndex& operator=(ApproximateIndex&&) noexcept;
    ~ApproximateIndex();

    /// The k nearest indexed rows by L2 among the `nprobe` nearest lists (nprobe = nlist: exact).
    /// \throws engine::InvalidInput for a query of the wrong size, k < 1.
    [[nodiscard]] std::vector<stages::Neighbor> search(std::span<const float> query, int32_t k,
                                                       int32_t nprobe) const;
    /// search() for several queries at once (count × dimension, row-major: the transformed
    /// queries of stages/descriptor_space.h): the k nearest of each query, query by query, with
    /// Neighbor::query set (stages::merge_neighbors makes them one list).
    /// \throws engine::InvalidInput for a size not a multiple of the dimension, k < 1.
    [[nodiscard]] std::vector<stages::Neighbor> search_batch(std::span<const float> queries,
                                                             int32_t k, int32_t nprobe) const;
    [[nodiscard]] int64_t size() const;
    [[nodiscard]] int64_t dimension() const;
    [[nodiscard]] int32_t nlist() const;

private:
    struct Impl;
    explicit ApproximateIndex(std::unique_ptr<Impl> impl);
    std::unique_ptr<Impl> impl_;
};

}  // namespace voxsphere::io
