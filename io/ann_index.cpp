#include "io/ann_index.h"

#include <faiss/IndexFlat.h>
#include <faiss/IndexIVFFlat.h>
#include <faiss/impl/FaissException.h>
#include <faiss/index_io.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "engine/errors.h"

namespace voxsphere::io {

struct ApproximateIndex::Impl {
    std::unique_ptr<faiss::IndexIVFFlat> index;
};

ApproximateIndex::ApproximateIndex(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
ApproximateIndex::ApproximateIndex(ApproximateIndex&&) noexcept = default;
ApproximateIndex& ApproximateIndex::operator=(ApproximateIndex&&) noexcept = default;
ApproximateIndex::~ApproximateIndex() = default;

ApproximateIndex ApproximateIndex::build(int64_t rows, int64_t dim,
                                         const stages::RowBlockReader& read,
                                         const IvfOptions& options) {
    if (dim < 1 || options.nlist < 1)
        throw engine::InvalidInput("index: dimension " + std::to_string(dim) + ", nlist " +
                                   std::to_string(options.nlist));
    const auto has_nan = [&](const float* x) {
        return std::any_of(x, x + dim, [](float v) { return std::isnan(v); });
    };
    // Training sample: evenly spaced rows (one read per row: a small fraction of the matrix).
    const int64_t want = std::min(rows, std::max<int64_t>(options.train_rows, options.nlist));
    std::vector<float> sample;
    std::vector<float> row(static_cast<size_t>(dim));
    for (int64_t i = 0; i < want; ++i) {
        const int64_t r = want == rows ? i : i * (rows / want);
        read(r, 1, row.data());
        if (!has_nan(row.data())) sample.insert(sample.end(), row.begin(), row.end());
    }
    const auto trained = static_cast<int64_t>(sample.size()) / dim;
    if (trained < options.nlist)
        throw engine::InvalidInput("index: " + std::to_string(trained) +
                                   " valid training rows for nlist " +
                                   std::to_string(options.nlist) + " (lower --nlist)");
    auto impl = std::make_unique<Impl>();
    auto* quantizer = new faiss::IndexFlatL2(dim);
    impl->index = std::make_unique<faiss::IndexIVFFlat>(quantizer, dim, options.nlist,
                                                        faiss::METRIC_L2);
    impl->index->own_fields = true;  // deletes the quantizer
    impl->index->train(trained, sample.data());
    sample = {};
    const int64_t block = std::max<int64_t>(1, options.block_rows);
    std::vector<float> data;
    std::vector<float> kept;
    std::vector<faiss::Index::idx_t> ids;
    for (int64_t first = 0; first < rows; first += block) {
        const int64_t count = std::min(block, rows - first);
        data.resize(static_cast<size_t>(count * dim));
        read(first, count, data.data());
        kept.clear();
        ids.clear();
        for (int64_t i = 0; i < count; ++i) {
            const float* x = data.data() + i * dim;
            if (has_nan(x)) continue;
            kept.insert(kept.end(), x, x + dim);
            ids.push_back(first + i);
        }
        impl->index->add_with_ids(static_cast<faiss::Index::idx_t>(ids.size()), kept.data(),
                                  ids.data());
    }
    return ApproximateIndex(std::move(impl));
}

ApproximateIndex ApproximateIndex::load(const std::string& path) {
    std::error_code ec;
    if (!std::filesystem::exists(path, ec))
        throw engine::IoError(path + ": no such index (build it with voxsphere index STORE)");
    std::unique_ptr<faiss::Index> any;
    try {
        any.reset(faiss::read_index(path.c_str()));
    } catch (const faiss::FaissException& e) {
        throw engine::IoError(path + ": not a FAISS index (" + e.what() + ")");
    }
    auto* ivf = dynamic_cast<faiss::IndexIVFFlat*>(any.get());
    if (ivf == nullptr) throw engine::IoError(path + ": not an IVF-Flat index");
    any.release();
    auto impl = std::make_unique<Impl>();
    impl->index.reset(ivf);
    return ApproximateIndex(std::move(impl));
}

void ApproximateIndex::save(const std::string& path) const {
    try {
        faiss::write_index(impl_->index.get(), path.c_str());
    } catch (const faiss::FaissException& e) {
        throw engine::IoError(path + ": cannot write the index (" + e.what() + ")");
    }
}

std::vector<stages::Neighbor> ApproximateIndex::search(std::span<const float> query, int32_t k,
                                                       int32_t nprobe) const {
    const auto& index = *impl_->index;
    if (k < 1 || query.size() != static_cast<size_t>(index.d))
        throw engine::InvalidInput("index search: k = " + std::to_string(k) + ", query of " +
                                   std::to_string(query.size()) + " values for dimension " +
                                   std::to_string(index.d));
    faiss::SearchParametersIVF params;
    params.nprobe = static_cast<size_t>(std::clamp<int64_t>(nprobe, 1, index.nlist));
    std::vector<float> distances(static_cast<size_t>(k));
    std::vector<faiss::Index::idx_t> labels(static_cast<size_t>(k));
    index.search(1, query.data(), k, distances.data(), labels.data(), &params);
    std::vector<stages::Neighbor> out;
    for (int32_t i = 0; i < k; ++i) {
        if (labels[static_cast<size_t>(i)] < 0) break;  // fewer than k in the probed lists
        out.push_back({labels[static_cast<size_t>(i)],
                       std::sqrt(std::max(0.0f, distances[static_cast<size_t>(i)]))});
    }
    return out;
}

std::vector<stages::Neighbor> ApproximateIndex::search_batch(std::span<const float> queries,
                                                             int32_t k, int32_t nprobe) const {
    const auto& index = *impl_->index;
    const auto dim = static_cast<size_t>(index.d);
    if (k < 1 || queries.empty() || queries.size() % dim != 0)
        throw engine::InvalidInput("index search: k = " + std::to_string(k) + ", " +
                                   std::to_string(queries.size()) +
                                   " query values for dimension " + std::to_string(index.d));
    const auto n = static_cast<faiss::Index::idx_t>(queries.size() / dim);
    faiss::SearchParametersIVF params;
    params.nprobe = static_cast<size_t>(std::clamp<int64_t>(nprobe, 1, index.nlist));
    const auto total = static_cast<size_t>(n) * static_cast<size_t>(k);
    std::vector<float> distances(total);
    std::vector<faiss::Index::idx_t> labels(total);
    index.search(n, queries.data(), k, distances.data(), labels.data(), &params);
    std::vector<stages::Neighbor> all;
    for (size_t i = 0; i < total; ++i) {
        if (labels[i] < 0) continue;  // fewer than k in the probed lists
        all.push_back({labels[i], std::sqrt(std::max(0.0f, distances[i])),
                       static_cast<int32_t>(i / static_cast<size_t>(k))});
    }
    return all;
}

int64_t ApproximateIndex::size() const { return impl_->index->ntotal; }
int64_t ApproximateIndex::dimension() const { return impl_->index->d; }
int32_t ApproximateIndex::nlist() const { return static_cast<int32_t>(impl_->index->nlist); }

}  // namespace voxsphere::io
