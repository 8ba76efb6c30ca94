#include "io/ann_index.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <set>

#include "engine/errors.h"
#include "io/store.h"
#include "stages/descriptor_space.h"
#include "stages/search.h"
#include "tests/helpers.h"

using namespace voxsphere;

namespace {

/// Clustered data (like descriptors of similar shapes): 200 centres, Gaussian spread 0.1.
std::vector<float> clustered(int64_t rows, int64_t dim, uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::normal_distribution<float> n;
    std::vector<float> centres(static_cast<size_t>(200 * dim));
    for (auto& c : centres) c = n(rng);
    std::vector<float> data(static_cast<size_t>(rows * dim));
    std::uniform_int_distribution<int64_t> pick(0, 199);
    for (int64_t r = 0; r < rows; ++r) {
        const int64_t c = pick(rng);
        for (int64_t j = 0; j < dim; ++j)
            data[static_cast<size_t>(r * dim + j)] =
                centres[static_cast<size_t>(c * dim + j)] + 0.1f * n(rng);
    }
    return data;
}

}  // namespace

TEST(AnnIndexTest, recall_against_exact_search_and_round_trip) {
    const int64_t rows = 20'000, dim = 16;
    auto data = clustered(rows, dim, 4);
    std::fill_n(data.begin() + 5 * dim, dim, std::numeric_limits<float>::quiet_NaN());
    const auto file = (voxsphere::testing::scratch_dir("ann") / "matrix.h5").string();
    io::write_descriptor_matrix(file, data, dim);
    const io::DescriptorMatrixReader m(file);
    const stages::RowBlockReader read = [&](int64_t first, int64_t count, float* out) {
        m.read(first, count, out);
    };
    io::IvfOptions o;
    o.nlist = 64;
    o.train_rows = 64 * 40;
    o.block_rows = 3000;
    const auto index = io::ApproximateIndex::build(rows, dim, read, o);
    EXPECT_EQ(index.size(), rows - 1);  // the NaN row is not indexed
    EXPECT_EQ(index.dimension(), dim);
    const auto path = (voxsphere::testing::scratch_dir("ann") / "matrix.ivf").string();
    index.save(path);
    const auto loaded = io::ApproximateIndex::load(path);
    EXPECT_EQ(loaded.nlist(), 64);

    std::mt19937_64 rng(8);
    std::uniform_int_distribution<int64_t> row_of(0, rows - 1);
    double recall_all = 0.0, recall_few = 0.0;
    const int queries = 50, k = 10;
    for (int q = 0; q < queries; ++q) {
        int64_t r = row_of(rng);
        if (r == 5) r = 6;
        std::vector<float> query(data.begin() + r * dim, data.begin() + (r + 1) * dim);
        for (auto& x : query) x += 0.01f;
        stages::SearchOptions so;
        so.k = k;
        const auto exact = stages::exact_knn(rows, dim, read, query, so);
        std::set<int64_t> truth;
        for (const auto& n : exact) truth.insert(n.row);
        auto recall = [&](const std::vector<stages::Neighbor>& got) {
            int hit = 0;
            for (const auto& n : got) hit += truth.count(n.row) ? 1 : 0;
            return static_cast<double>(hit) / k;
        };
        // Probing every list is an exact search.
        const auto all = loaded.search(query, k, 64);
        recall_all += recall(all);
        ASSERT_EQ(all.size(), static_cast<size_t>(k));
        EXPECT_NEAR(all[0].distance, exact[0].distance, 1e-4);
        recall_few += recall(loaded.search(query, k, 4));
    }
    EXPECT_EQ(recall_all / queries, 1.0);
    // 4 of 64 lists on 200 tight clusters: measured 1.0 here; clusters split over lists can
    // lose a few neighbours, so the bound is 0.9.
    EXPECT_GE(recall_few / queries, 0.9);
    EXPECT_THROW((void)loaded.search(std::vector<float>(3, 0.f), k, 4), engine::InvalidInput);
    EXPECT_THROW((void)io::ApproximateIndex::load(file + ".none"), engine::IoError);
    EXPECT_THROW((void)io::ApproximateIndex::load(file), engine::IoError);  // HDF5, not FAISS
    o.nlist = 30000;
    EXPECT_THROW((void)io::ApproximateIndex::build(rows, dim, read, o), engine::InvalidInput);
}

// Aligned descriptors: the index holds one row per object and is searched with the 4 rotated
// queries T_S q (stages/descriptor_space.h), merged; its recall against the exact minimum.
TEST(AnnIndexTest, sign_pattern_queries_recall_against_exact_min_search) {
    stages::DescriptorOptions d;
    d.kind = stages::DescriptorKind::aligned;
    d.aligned_degree = 2;
    const int64_t rows = 20'000, dim = stages::descriptor_dimension(d);
    const auto data = clustered(rows, dim, 9);
    const stages::RowBlockReader read = [&](int64_t first, int64_t count, float* out) {
        std::copy_n(data.data() + first * dim, count * dim, out);
    };
    io::IvfOptions o;
    o.nlist = 64;
    o.train_rows = 64 * 40;
    const auto index = io::ApproximateIndex::build(rows, dim, read, o);
    const auto patterns = stages::sign_patterns(d, false);
    std::mt19937_64 rng(2);
    std::uniform_int_distribution<int64_t> row_of(0, rows - 1);
    const int queries = 40, k = 10;
    double recall = 0.0;
    for (int q = 0; q < queries; ++q) {
        // A stored row seen in another of its frames: T_S x for a random rotation pattern.
        const int64_t r = row_of(rng);
        const int32_t p = patterns[static_cast<size_t>(q % 4)];
        const auto query = stages::transformed_queries(
            std::span<const float>(data).subspan(static_cast<size_t>(r * dim),
                                                 static_cast<size_t>(dim)),
            d, {&p, 1});
        const auto t = stages::transformed_queries(query, d, patterns);
        stages::SearchOptions so;
        so.k = k;
        const auto exact = stages::exact_knn_min(rows, dim, read, t, so);
        EXPECT_EQ(exact[0].row, r);
        EXPECT_EQ(exact[0].distance, 0.0);
        std::set<int64_t> truth;
        for (const auto& n : exact) truth.insert(n.row);
        const auto got = stages::merge_neighbors(index.search_batch(t, k, 8), k);
        ASSERT_EQ(got.size(), static_cast<size_t>(k));
        for (const auto& n : got) recall += truth.count(n.row) ? 1.0 : 0.0;
    }
    EXPECT_GE(recall / (queries * k), 0.9);
    EXPECT_THROW((void)index.search_batch(std::vector<float>(3, 0.f), k, 4),
                 engine::InvalidInput);
}
