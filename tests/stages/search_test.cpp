#include "stages/search.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>

#include "engine/errors.h"

using namespace voxsphere;

namespace {

struct Matrix {
    int64_t rows, dim;
    std::vector<float> data;
    stages::RowBlockReader reader(int* calls = nullptr) const {
        return [this, calls](int64_t first, int64_t count, float* out) {
            ASSERT_GE(first, 0);
            ASSERT_LE(first + count, rows);
            if (calls != nullptr) ++*calls;
            std::copy_n(data.data() + first * dim, count * dim, out);
        };
    }
};

Matrix random_matrix(int64_t rows, int64_t dim, uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::normal_distribution<float> n;
    Matrix m{rows, dim, std::vector<float>(static_cast<size_t>(rows * dim))};
    for (auto& x : m.data) x = n(rng);
    return m;
}

/// Brute force in double: every row's distance, sorted (distance, row).
std::vector<stages::Neighbor> brute_force(const Matrix& m, const std::vector<float>& q,
                                          stages::Metric metric) {
    std::vector<stages::Neighbor> all;
    for (int64_t r = 0; r < m.rows; ++r) {
        const float* x = &m.data[static_cast<size_t>(r * m.dim)];
        if (std::any_of(x, x + m.dim, [](float v) { return std::isnan(v); })) continue;
        double d2 = 0, dot = 0, nx = 0, nq = 0;
        for (int64_t j = 0; j < m.dim; ++j) {
            const double a = x[j], b = q[static_cast<size_t>(j)];
            d2 += (a - b) * (a - b);
            dot += a * b;
            nx += a * a;
            nq += b * b;
        }
        all.push_back({r, metric == stages::Metric::l2 ? std::sqrt(d2)
                                                       : 1.0 - dot / std::sqrt(nx * nq)});
    }
    std::sort(all.begin(), all.end(), [](const auto& a, const auto& b) {
        return a.distance < b.distance || (a.distance == b.distance && a.row < b.row);
    });
    return all;
}

}  // namespace

TEST(SearchTest, matches_brute_force_for_any_block_size) {
    Matrix m = random_matrix(20'000, 24, 5);
    // Objects without descriptors are NaN rows: never returned.
    for (int64_t r : {0, 17, 9'999, 19'999})
        std::fill_n(m.data.begin() + r * m.dim, m.dim, std::numeric_limits<float>::quiet_NaN());
    std::mt19937_64 rng(9);
    std::normal_distribution<float> n;
    for (auto metric : {stages::Metric::l2, stages::Metric::cosine}) {
        for (int trial = 0; trial < 3; ++trial) {
            std::vector<float> q(static_cast<size_t>(m.dim));
            for (auto& x : q) x = n(rng);
            const auto expected = brute_force(m, q, metric);
            for (int64_t block : {333, 4096, 65536}) {
                SCOPED_TRACE(block);
                stages::SearchOptions o;
                o.k = 25;
                o.metric = metric;
                o.block_rows = block;
                int calls = 0;
                const auto got = stages::exact_knn(m.rows, m.dim, m.reader(&calls), q, o);
                EXPECT_EQ(calls, static_cast<int>((m.rows + block - 1) / block));
                ASSERT_EQ(got.size(), 25u);
                for (size_t i = 0; i < got.size(); ++i) {
                    EXPECT_EQ(got[i].row, expected[i].row) << i;
                    EXPECT_NEAR(got[i].distance, expected[i].distance,
                                1e-5 * std::max(1.0, expected[i].distance));
                }
            }
        }
    }
}

TEST(SearchTest, a_stored_row_finds_itself_at_distance_zero) {
    const Matrix m = random_matrix(5'000, 30, 2);
    for (int64_t r : {0, 1234, 4'999}) {
        const std::vector<float> q(m.data.begin() + r * m.dim, m.data.begin() + (r + 1) * m.dim);
        stages::SearchOptions o;
        o.k = 3;
        const auto got = stages::exact_knn(m.rows, m.dim, m.reader(), q, o);
        ASSERT_EQ(got.size(), 3u);
        EXPECT_EQ(got[0].row, r);
        EXPECT_EQ(got[0].distance, 0.0);
        EXPECT_GT(got[1].distance, 0.0);
        o.metric = stages::Metric::cosine;
        EXPECT_EQ(stages::exact_knn(m.rows, m.dim, m.reader(), q, o)[0].row, r);
    }
}

TEST(SearchTest, few_rows_and_bad_arguments) {
    Matrix m = random_matrix(4, 3, 1);
    std::fill_n(m.data.begin() + 3, 3, std::numeric_limits<float>::quiet_NaN());
    const std::vector<float> q{0.f, 0.f, 0.f};
    stages::SearchOptions o;
    o.k = 10;
    EXPECT_EQ(stages::exact_knn(m.rows, m.dim, m.reader(), q, o).size(), 3u);  // one NaN row
    o.block_rows = 1;  // a block per row: the same answer
    const auto one = stages::exact_knn(m.rows, m.dim, m.reader(), q, o);
    o.block_rows = 4;
    const auto all = stages::exact_knn(m.rows, m.dim, m.reader(), q, o);
    ASSERT_EQ(one.size(), all.size());
    for (size_t i = 0; i < one.size(); ++i) EXPECT_EQ(one[i].row, all[i].row);
    EXPECT_TRUE(stages::exact_knn(0, m.dim, m.reader(), q, o).empty());
    EXPECT_THROW((void)stages::exact_knn(m.rows, m.dim, m.reader(), {q.data(), 2}, o),
                 engine::InvalidInput);
    const std::vector<float> nan_query{0.f, std::numeric_limits<float>::quiet_NaN(), 0.f};
    EXPECT_THROW((void)stages::exact_knn(m.rows, m.dim, m.reader(), nan_query, o),
                 engine::InvalidInput);
    o.k = 0;
    EXPECT_THROW((void)stages::exact_knn(m.rows, m.dim, m.reader(), q, o), engine::InvalidInput);
    // A reader failure reaches the caller.
    o.k = 1;
    o.block_rows = 1;
    const stages::RowBlockReader failing = [](int64_t first, int64_t, float*) {
        if (first == 2) throw std::runtime_error("read failed");
    };
    EXPECT_THROW((void)stages::exact_knn(4, 3, failing, q, o), std::runtime_error);
}

// Several queries (the sign patterns' T_S q): the distance of a row is the minimum over them.
TEST(SearchTest, min_over_queries_matches_brute_force) {
    Matrix m = random_matrix(3000, 12, 21);
    std::fill_n(m.data.begin() + 7 * 12, 12, std::numeric_limits<float>::quiet_NaN());
    std::mt19937_64 rng(4);
    std::normal_distribution<float> n;
    std::vector<float> queries(4 * 12);
    for (auto& x : queries) x = n(rng);
    for (auto metric : {stages::Metric::l2, stages::Metric::cosine}) {
        std::vector<stages::Neighbor> all;
        for (int j = 0; j < 4; ++j) {
            const std::vector<float> q(queries.begin() + j * 12, queries.begin() + (j + 1) * 12);
            for (auto nb : brute_force(m, q, metric)) {
                nb.query = j;
                all.push_back(nb);
            }
        }
        const auto truth = stages::merge_neighbors(all, 15);
        for (int64_t block : {64, 1000, 65536}) {
            stages::SearchOptions o;
            o.k = 15;
            o.metric = metric;
            o.block_rows = block;
            const auto got = stages::exact_knn_min(m.rows, m.dim, m.reader(), queries, o);
            ASSERT_EQ(got.size(), truth.size());
            for (size_t i = 0; i < got.size(); ++i) {
                EXPECT_EQ(got[i].row, truth[i].row);
                EXPECT_EQ(got[i].query, truth[i].query);
                EXPECT_NEAR(got[i].distance, truth[i].distance, 1e-5);
            }
        }
    }
    stages::SearchOptions o;
    EXPECT_THROW((void)stages::exact_knn_min(m.rows, m.dim, m.reader(),
                                             std::span<const float>(queries).first(13), o),
                 engine::InvalidInput);
}
