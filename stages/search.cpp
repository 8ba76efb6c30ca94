#include "stages/search.h"

#include <algorithm>
#include <cmath>
#include <future>

#include <Eigen/Core>
#include <tbb/blocked_range.h>
#include <tbb/combinable.h>
#include <tbb/parallel_for.h>

#include "engine/errors.h"

namespace voxsphere::stages {

namespace {

using RowBlock = Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic,
                                                Eigen::RowMajor>>;
constexpr int64_t kGrainRows = 2048;

bool closer(const Neighbor& a, const Neighbor& b) {
    return a.distance < b.distance || (a.distance == b.distance && a.row < b.row);
}

/// The k best seen so far (a max-heap on `closer`).
struct TopK {
    size_t k = 0;
    std::vector<Neighbor> heap;

    void offer(int64_t row, double distance, int32_t query) {
        const Neighbor n{row, distance, query};
        if (heap.size() < k) {
            heap.push_back(n);
            std::push_heap(heap.begin(), heap.end(), closer);
        } else if (closer(n, heap.front())) {
            std::pop_heap(heap.begin(), heap.end(), closer);
            heap.back() = n;
            std::push_heap(heap.begin(), heap.end(), closer);
        }
    }
    /// Worst distance kept (the bound a candidate must beat), +inf until k are kept.
    [[nodiscard]] double bound() const {
        return heap.size() < k ? INFINITY : heap.front().distance;
    }
};

}  // namespace

std::optional<Metric> metric_from_string(const std::string& s) {
    if (s == "l2") return Metric::l2;
    if (s == "cosine") return Metric::cosine;
    return std::nullopt;
}

std::vector<Neighbor> exact_knn(int64_t rows, int64_t dim, const RowBlockReader& read,
                                std::span<const float> query, const SearchOptions& options) {
    if (options.k < 1) throw engine::InvalidInput("search: k = " + std::to_string(options.k) +
                                                  " (must be at least 1)");
    if (dim < 1 || query.size() != static_cast<size_t>(dim))
        throw engine::InvalidInput("search: query has " + std::to_string(query.size()) +
                                   " values, the descriptors " + std::to_string(dim));
    return exact_knn_min(rows, dim, read, query, options);
}

std::vector<Neighbor> merge_neighbors(std::vector<Neighbor> all, int32_t k) {
    // Each row at its smallest distance (ties: the first query), then the k nearest.
    std::sort(all.begin(), all.end(), [](const Neighbor& a, const Neighbor& b) {
        return a.row < b.row || (a.row == b.row && (a.distance < b.distance ||
                                                    (a.distance == b.distance && a.query < b.query)));
    });
    all.erase(std::unique(all.begin(), all.end(),
                          [](const Neighbor& a, const Neighbor& b) { return a.row == b.row; }),
              all.end());
    std::sort(all.begin(), all.end(), closer);
    if (all.size() > static_cast<size_t>(std::max(k, 0))) all.resize(static_cast<size_t>(k));
    return all;
}

std::vector<Neighbor> exact_knn_min(int64_t rows, int64_t dim, const RowBlockReader& read,
                                    std::span<const float> queries, const SearchOptions& options) {
    if (options.k < 1) throw engine::InvalidInput("search: k = " + std::to_string(options.k) +
                                                  " (must be at least 1)");
    if (dim < 1 || queries.empty() || queries.size() % static_cast<size_t>(dim) != 0)
        throw engine::InvalidInput("search: " + std::to_string(queries.size()) +
                                   " query values for descriptors of " + std::to_string(dim));
    if (std::any_of(queries.begin(), queries.end(), [](float v) { return std::isnan(v); }))
        throw engine::InvalidInput("search: the query descriptor has NaN values");
    const auto count_q = static_cast<Eigen::Index>(queries.size() / static_cast<size_t>(dim));
    const Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>
        qs(queries.data(), count_q, dim);
    std::vector<double> q_norms(static_cast<size_t>(count_q));
    for (Eigen::Index j = 0; j < count_q; ++j)
        q_norms[static_cast<size_t>(j)] = qs.row(j).cast<double>().norm();
    const int64_t block_rows = std::max<int64_t>(1, options.block_rows);

    tbb::combinable<TopK> local([&] { return TopK{static_cast<size_t>(options.k), {}}; });
    auto scan = [&](const float* data, int64_t first, int64_t count) {
        tbb::parallel_for(
            tbb::blocked_range<int64_t>(0, count, kGrainRows),
            [&](const tbb::blocked_range<int64_t>& r) {
                const RowBlock x(data + r.begin() * dim, r.end() - r.begin(), dim);
                TopK& top = local.local();
                // Per row: the smallest value over the queries and the first query reaching it.
                Eigen::VectorXd best = Eigen::VectorXd::Constant(x.rows(), INFINITY);
                Eigen::VectorXi which = Eigen::VectorXi::Zero(x.rows());
                std::vector<uint8_t> valid(static_cast<size_t>(x.rows()), 0);
                const Eigen::VectorXf norms =
                    options.metric == Metric::l2 ? Eigen::VectorXf() : x.rowwise().norm();
                for (Eigen::Index j = 0; j < count_q; ++j) {
                    const auto q = qs.row(j);
                    if (options.metric == Metric::l2) {
                        // Differences, not ‖x‖² − 2x·q + ‖q‖²: an identical row gives exactly 0.
                        const Eigen::VectorXf d = (x.rowwise() - q).rowwise().squaredNorm();
                        for (Eigen::Index i = 0; i < d.size(); ++i) {
                            const double v = d(i);
                            if (!(v < INFINITY)) continue;  // NaN row (or overflow)
                            valid[static_cast<size_t>(i)] = 1;
                            if (v < best(i)) best(i) = v, which(i) = static_cast<int>(j);
                        }
                    } else {
                        const Eigen::VectorXf dots = x * q.transpose();
                        for (Eigen::Index i = 0; i < dots.size(); ++i) {
                            if (std::isnan(dots(i)) || std::isnan(norms(i))) continue;
                            valid[static_cast<size_t>(i)] = 1;
                            const double denom =
                                static_cast<double>(norms(i)) * q_norms[static_cast<size_t>(j)];
                            // Clamped: float rounding gives −1e-7 for a row equal to the query.
                            const double v =
                                denom > 0.0 ? std::clamp(1.0 - static_cast<double>(dots(i)) / denom,
                                                         0.0, 2.0)
                                            : 1.0;
                            if (v < best(i)) best(i) = v, which(i) = static_cast<int>(j);
                        }
                    }
                }
                for (Eigen::Index i = 0; i < x.rows(); ++i) {
                    if (!valid[static_cast<size_t>(i)]) continue;
                    const double v = best(i);
                    if (options.metric == Metric::l2) {
                        if (v <= top.bound() * top.bound() || top.heap.size() < top.k)
                            top.offer(first + r.begin() + i, std::sqrt(v), which(i));
                    } else if (v <= top.bound()) {
                        top.offer(first + r.begin() + i, v, which(i));
                    }
                }
            });
    };

    std::vector<float> current, next;
    if (rows > 0) {
        current.resize(static_cast<size_t>(std::min(rows, block_rows) * dim));
        read(0, std::min(rows, block_rows), current.data());
    }
    for (int64_t first = 0; first < rows; first += block_rows) {
        const int64_t count = std::min(block_rows, rows - first);
        const int64_t next_first = first + count;
        std::future<void> pending;
        if (next_first < rows) {
            const int64_t next_count = std::min(block_rows, rows - next_first);
            next.resize(static_cast<size_t>(next_count * dim));
            // One reader thread at a time (HDF5 is not thread-safe); the scan runs meanwhile.
            pending = std::async(std::launch::async,
                                 [&, next_first, next_count] { read(next_first, next_count, next.data()); });
        }
        try {
            scan(current.data(), first, count);
        } catch (...) {
            if (pending.valid()) pending.wait();
            throw;
        }
        if (pending.valid()) pending.get();
        std::swap(current, next);
    }

    std::vector<Neighbor> all;
    local.combine_each([&](const TopK& t) { all.insert(all.end(), t.heap.begin(), t.heap.end()); });
    std::sort(all.begin(), all.end(), closer);
    if (all.size() > static_cast<size_t>(options.k)) all.resize(static_cast<size_t>(options.k));
    return all;
}

}  // namespace voxsphere::stages
