#include "io/store.h"

#if __has_include(<hdf5.h>)
#include <hdf5.h>
#else
#include <hdf5/serial/hdf5.h>
#endif

#include <gtest/gtest.h>

#include <cmath>
#include <unistd.h>

#include <bit>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>

#include "engine/errors.h"

namespace voxsphere::io {
namespace {

namespace fs = std::filesystem;
using engine::ObjectRecord;

fs::path test_root() {
    return fs::temp_directory_path() / ("voxsphere_store_test_" + std::to_string(::getpid()));
}

/// Removes this process's temp folder after the last test.
class TempCleanup : public ::testing::Environment {
public:
    void TearDown() override {
        std::error_code ec;
        fs::remove_all(test_root(), ec);
    }
};
[[maybe_unused]] const auto* const kCleanup =
    ::testing::AddGlobalTestEnvironment(new TempCleanup);

/// A fresh, empty folder for one test.
fs::path temp_dir(const std::string& name) {
    const fs::path dir = test_root() / name;
    fs::remove_all(dir);
    fs::create_directories(dir);
    return dir;
}

template <class T>
std::vector<T> random_vector(std::mt19937_64& rng, size_t n, T lo, T hi) {
    std::vector<T> v(n);
    if constexpr (std::is_floating_point_v<T>) {
        std::uniform_real_distribution<T> d(lo, hi);
        for (auto& x : v) x = d(rng);
    } else {
        std::uniform_int_distribution<T> d(lo, hi);
        for (auto& x : v) x = d(rng);
    }
    return v;
}

/// A done record with random arrays of `nv` vertices (not a real surface: the store does not
/// care about geometry). Odd seeds get a ring_edge flag per ring entry, even seeds none.
ObjectRecord done_record(const std::string& id, int32_t nv, int32_t degree, uint64_t seed) {
    std::mt19937_64 rng(seed);
    ObjectRecord r;
    r.id = id;
    r.source = "/data/" + id + ".nii.gz";
    r.label = static_cast<int64_t>(seed % 100) + 1;
    r.status = engine::ObjectStatus::done;
    r.method = "hierarchy";
    r.frame.size = {40, 50, 60 + static_cast<int64_t>(seed)};
    r.frame.spacing = {0.5, 0.75, 1.25};
    r.frame.origin = {-10.0, 3.5, 1e-9};
    r.frame.direction = {0, 1, 0, -1, 0, 0, 0, 0, 1};
    r.extract = {1000, 3, 17, 2, 5, 988, 988 * 0.5 * 0.75 * 1.25};
    const int32_t nf = 2 * nv - 4;
    auto& s = r.surface;
    s.vertices = random_vector<double>(rng, 3 * size_t(nv), -50.0, 50.0);
    s.lattice = random_vector<int32_t>(rng, 3 * size_t(nv), 0, 60);
    s.triangles = random_vector<int32_t>(rng, 3 * size_t(nf), 0, nv - 1);
    s.quads = random_vector<int32_t>(rng, 4 * size_t(nf / 2), 0, nv - 1);
    s.ring.offsets.resize(size_t(nv) + 1);
    for (int32_t v = 0; v < nv; ++v) s.ring.offsets[size_t(v) + 1] = s.ring.offsets[v] + 4 + v % 5;
    s.ring.neighbors = random_vector<int32_t>(rng, size_t(s.ring.offsets.back()), 0, nv - 1);
    if (seed % 2 == 1) {
        std::bernoulli_distribution edge(0.6);
        s.ring_edge.resize(s.ring.neighbors.size());
        for (auto& e : s.ring_edge) e = edge(rng) ? 1 : 0;
    }
    s.midpoint_vertices = static_cast<int64_t>(3 * seed + 1);
    s.split_vertices = static_cast<int64_t>(seed);
    r.north = 0;
    r.south = nv - 1;
    r.sphere = random_vector<double>(rng, 3 * size_t(nv), -1.0, 1.0);
    r.theta = random_vector<double>(rng, size_t(nv), 0.0, 3.14159);
    r.phi = random_vector<double>(rng, size_t(nv), 0.0, 6.28318);
    r.latitude_report = {"cg", 123, 1.5e-11, true};
    r.longitude_report = {"bicgstab", 456, 2.5e-3, false};
    r.metrics = {0, 12.566370614359172, 0.123, 0.25, 4.5, 0.01, 0.21, 1234.5};
    r.optimize.ran = true;
    r.optimize.objective = "combined";
    r.optimize.variables = "tangent";
    r.optimize.solver = "lbfgs";
    r.optimize.termination = "untangle: untangled; optimize: relative decrease below tolerance";
    r.optimize.iterations = 77 + static_cast<int32_t>(seed);
    r.optimize.untangle_iterations = 5;
    r.optimize.area_bound_iterations = 7;
    r.clusters.ran = true;
    r.clusters.method = "cluster_resolve";
    r.clusters.uniform_edge_length = 0.0319;
    r.clusters.cluster_edge_length = 0.0036;
    r.clusters.clusters = 2;
    r.clusters.sizes = {281, 4 + static_cast<int32_t>(seed)};
    r.clusters.clusters_after = 1;
    r.clusters.rounds = 3;
    r.clusters.transforms = 5;
    r.clusters.rejected = 1;
    r.clusters.reembedded = 7;
    r.clusters.flips_before = 0;
    r.clusters.flips_after = 0;
    r.clusters.area_ratio_min_before = 5.6e-15;
    r.clusters.area_ratio_min_after = 5.4e-14;
    r.clusters.area_ratio_max_before = 11.6;
    r.clusters.area_ratio_max_after = 12.1;
    r.optimize.evaluations = 91;
    r.optimize.cg_iterations = 377;
    r.optimize.objective_before = 38.5;
    r.optimize.objective_after = 0.0062;
    r.optimize.before = {12, 12.5, 1.31, 6.2e-3, 291.0, 0.4, 0.635, 1234.5};
    r.optimize.after = r.metrics;
    r.optimize.seconds = 0.52;
    r.sh_degree = degree;
    r.coefficients = random_vector<double>(rng, 3 * size_t((degree + 1) * (degree + 1)), -5.0,
                                           5.0);
    for (int32_t l : {1, 5, degree}) {
        r.reconstruction.push_back({l, 1.0 / l, 2.0 / l, 3.0 / l, 4.0 / l, 1000.0 + l, -0.01 * l,
                                    990.0 + l, 500.0 + l, -0.02 * l});
    }
    r.timings = {{"load", 0.01, 1000, 1 << 20}, {"surface", 0.25, 200000, 3 << 20},
                 {"optimize", 1.5, 300000, 5 << 20}};
    r.normalized_coefficients = random_vector<double>(rng, r.coefficients.size(), -5.0, 5.0);
    for (size_t k = 0; k < 9; ++k) {
        r.normalize_rotation[k] = 0.1 * static_cast<double>(k) + 0.01 * static_cast<double>(seed);
        r.normalize_parameter_rotation[k] = -0.2 * static_cast<double>(k);
    }
    r.normalize_translation = {1.5, -2.5, 3.25 + static_cast<double>(seed)};
    r.ellipsoid_axes = {20.0, 12.0, 8.0 / static_cast<double>(seed)};
    r.shape_scale = 1.0 + 0.5 * static_cast<double>(seed);
    for (int k = 0; k < 6; ++k) r.descriptors.push_back(static_cast<float>(seed) + 0.125f * static_cast<float>(k));
    r.kernel.computed = true;
    r.kernel.star_shaped = seed % 2 == 0;
    r.kernel.voxels = 1000 + static_cast<int64_t>(seed);
    r.kernel.boundary_voxels = 400;
    r.kernel.half_spaces = 399;
    r.kernel.early_removed = 17;
    r.kernel.applied = 382;
    r.kernel.radial_flips = 3;
    r.kernel.repaired_vertices = 21;
    r.kernel.centre_index = {10.25, 11.5, 12.0 + 1.0 / 3.0};
    r.kernel.centre = {-1.5, 2.0 / 7.0, 1e-12};
    const auto runs = random_vector<int32_t>(rng, 4 * (5 + seed % 7), 0, 1000);
    r.kernel_runs.assign(runs.begin(), runs.end());
    return r;
}

ObjectRecord failed_record(const std::string& id) {
    ObjectRecord r;
    r.id = id;
    r.source = "/data/" + id + ".nrrd";
    r.label = 7;
    r.status = engine::ObjectStatus::failed;
    r.reason = "genus 1: Euler characteristic 0 (V−E+F), not 2 — ünïcödé";
    r.failed_stage = "topology";
    r.method = "";
    r.extract.input_voxels = 42;
    r.timings = {{"load", 0.002, 10, 100}, {"extract", 0.003, 20, 200}};
    return r;
}

void expect_bits(double a, double b, const std::string& what) {
    EXPECT_EQ(std::bit_cast<uint64_t>(a), std::bit_cast<uint64_t>(b)) << what << ": " << a
                                                                      << " vs " << b;
}

void expect_bits(const std::vector<double>& a, const std::vector<double>& b,
                 const std::string& what) {
    ASSERT_EQ(a.size(), b.size()) << what;
    for (size_t i = 0; i < a.size(); ++i) {
        if (std::bit_cast<uint64_t>(a[i]) != std::bit_cast<uint64_t>(b[i])) {
            ADD_FAILURE() << what << "[" << i << "]: " << a[i] << " vs " << b[i];
            return;
        }
    }
}

void expect_same(const ObjectRecord& a, const ObjectRecord& b) {
    const std::string w = "object " + a.id + ": ";
    EXPECT_EQ(a.id, b.id);
    EXPECT_EQ(a.source, b.source) << w;
    EXPECT_EQ(a.label, b.label) << w;
    EXPECT_EQ(a.status, b.status) << w;
    EXPECT_EQ(a.reason, b.reason) << w;
    EXPECT_EQ(a.failed_stage, b.failed_stage) << w;
    EXPECT_EQ(a.method, b.method) << w;
    EXPECT_EQ(a.frame.size, b.frame.size) << w;
    for (int k = 0; k < 3; ++k) expect_bits(a.frame.spacing[k], b.frame.spacing[k], w + "spacing");
    for (int k = 0; k < 3; ++k) expect_bits(a.frame.origin[k], b.frame.origin[k], w + "origin");
    for (int k = 0; k < 9; ++k) {
        expect_bits(a.frame.direction[k], b.frame.direction[k], w + "direction");
    }
    EXPECT_EQ(a.extract.input_voxels, b.extract.input_voxels) << w;
    EXPECT_EQ(a.extract.components, b.extract.components) << w;
    EXPECT_EQ(a.extract.removed_voxels, b.extract.removed_voxels) << w;
    EXPECT_EQ(a.extract.cavities, b.extract.cavities) << w;
    EXPECT_EQ(a.extract.filled_voxels, b.extract.filled_voxels) << w;
    EXPECT_EQ(a.extract.object_voxels, b.extract.object_voxels) << w;
    expect_bits(a.extract.voxel_volume, b.extract.voxel_volume, w + "voxel_volume");
    expect_bits(a.surface.vertices, b.surface.vertices, w + "vertices");
    EXPECT_EQ(a.surface.lattice, b.surface.lattice) << w;
    EXPECT_EQ(a.surface.quads, b.surface.quads) << w;
    EXPECT_EQ(a.surface.triangles, b.surface.triangles) << w;
    EXPECT_EQ(a.surface.ring.offsets, b.surface.ring.offsets) << w;
    EXPECT_EQ(a.surface.ring.neighbors, b.surface.ring.neighbors) << w;
    EXPECT_EQ(a.surface.ring_edge, b.surface.ring_edge) << w;
    EXPECT_EQ(a.surface.midpoint_vertices, b.surface.midpoint_vertices) << w;
    EXPECT_EQ(a.surface.split_vertices, b.surface.split_vertices) << w;
    EXPECT_EQ(a.north, b.north) << w;
    EXPECT_EQ(a.south, b.south) << w;
    expect_bits(a.sphere, b.sphere, w + "sphere");
    expect_bits(a.theta, b.theta, w + "theta");
    expect_bits(a.phi, b.phi, w + "phi");
    for (auto rep : {&ObjectRecord::latitude_report, &ObjectRecord::longitude_report}) {
        EXPECT_EQ((a.*rep).solver, (b.*rep).solver) << w;
        EXPECT_EQ((a.*rep).iterations, (b.*rep).iterations) << w;
        expect_bits((a.*rep).residual, (b.*rep).residual, w + "residual");
        EXPECT_EQ((a.*rep).converged, (b.*rep).converged) << w;
    }
    EXPECT_EQ(a.metrics.flips, b.metrics.flips) << w;
    expect_bits(a.metrics.spherical_area_sum, b.metrics.spherical_area_sum, w + "area sum");
    expect_bits(a.metrics.area_distortion, b.metrics.area_distortion, w + "D_A");
    expect_bits(a.metrics.area_ratio_min, b.metrics.area_ratio_min, w + "r min");
    expect_bits(a.metrics.area_ratio_max, b.metrics.area_ratio_max, w + "r max");
    expect_bits(a.metrics.area_ratio_outside, b.metrics.area_ratio_outside, w + "r out");
    expect_bits(a.metrics.length_distortion, b.metrics.length_distortion, w + "D_L");
    expect_bits(a.metrics.surface_area, b.metrics.surface_area, w + "area");
    EXPECT_EQ(a.optimize.ran, b.optimize.ran) << w;
    EXPECT_EQ(a.optimize.objective, b.optimize.objective) << w;
    EXPECT_EQ(a.optimize.variables, b.optimize.variables) << w;
    EXPECT_EQ(a.optimize.solver, b.optimize.solver) << w;
    EXPECT_EQ(a.optimize.termination, b.optimize.termination) << w;
    EXPECT_EQ(a.optimize.iterations, b.optimize.iterations) << w;
    EXPECT_EQ(a.optimize.untangle_iterations, b.optimize.untangle_iterations) << w;
    EXPECT_EQ(a.optimize.area_bound_iterations, b.optimize.area_bound_iterations) << w;
    EXPECT_EQ(a.clusters.ran, b.clusters.ran) << w;
    EXPECT_EQ(a.clusters.method, b.clusters.method) << w;
    EXPECT_EQ(a.clusters.sizes, b.clusters.sizes) << w;
    EXPECT_EQ(a.clusters.clusters, b.clusters.clusters) << w;
    EXPECT_EQ(a.clusters.clusters_after, b.clusters.clusters_after) << w;
    EXPECT_EQ(a.clusters.rounds, b.clusters.rounds) << w;
    EXPECT_EQ(a.clusters.transforms, b.clusters.transforms) << w;
    EXPECT_EQ(a.clusters.rejected, b.clusters.rejected) << w;
    EXPECT_EQ(a.clusters.reembedded, b.clusters.reembedded) << w;
    EXPECT_EQ(a.clusters.flips_before, b.clusters.flips_before) << w;
    EXPECT_EQ(a.clusters.flips_after, b.clusters.flips_after) << w;
    expect_bits(a.clusters.uniform_edge_length, b.clusters.uniform_edge_length, w + "uniform_edge_length");
    expect_bits(a.clusters.cluster_edge_length, b.clusters.cluster_edge_length, w + "cluster_edge_length");
    expect_bits(a.clusters.area_ratio_min_before, b.clusters.area_ratio_min_before, w + "area_ratio_min_before");
    expect_bits(a.clusters.area_ratio_min_after, b.clusters.area_ratio_min_after, w + "area_ratio_min_after");
    expect_bits(a.clusters.area_ratio_max_before, b.clusters.area_ratio_max_before, w + "area_ratio_max_before");
    expect_bits(a.clusters.area_ratio_max_after, b.clusters.area_ratio_max_after, w + "area_ratio_max_after");
    EXPECT_EQ(a.optimize.evaluations, b.optimize.evaluations) << w;
    EXPECT_EQ(a.optimize.cg_iterations, b.optimize.cg_iterations) << w;
    expect_bits(a.optimize.objective_before, b.optimize.objective_before, w + "f before");
    expect_bits(a.optimize.objective_after, b.optimize.objective_after, w + "f after");
    expect_bits(a.optimize.seconds, b.optimize.seconds, w + "opt seconds");
    EXPECT_EQ(a.optimize.before.flips, b.optimize.before.flips) << w;
    expect_bits(a.optimize.before.area_distortion, b.optimize.before.area_distortion, w + "D_A0");
    expect_bits(a.optimize.before.area_ratio_min, b.optimize.before.area_ratio_min, w + "rmin0");
    expect_bits(a.optimize.before.area_ratio_max, b.optimize.before.area_ratio_max, w + "rmax0");
    expect_bits(a.optimize.before.length_distortion, b.optimize.before.length_distortion,
                w + "D_L0");
    if (a.optimize.ran)
        expect_bits(a.optimize.after.area_distortion, b.optimize.after.area_distortion, w + "D_A1");
    EXPECT_EQ(a.sh_degree, b.sh_degree) << w;
    expect_bits(a.coefficients, b.coefficients, w + "coefficients");
    ASSERT_EQ(a.reconstruction.size(), b.reconstruction.size()) << w;
    for (size_t i = 0; i < a.reconstruction.size(); ++i) {
        const auto &x = a.reconstruction[i], &y = b.reconstruction[i];
        EXPECT_EQ(x.degree, y.degree) << w;
        expect_bits(x.rms, y.rms, w + "rms");
        expect_bits(x.max, y.max, w + "max");
        expect_bits(x.rms_voxels, y.rms_voxels, w + "rms_voxels");
        expect_bits(x.max_voxels, y.max_voxels, w + "max_voxels");
        expect_bits(x.volume, y.volume, w + "volume");
        expect_bits(x.volume_rel_error, y.volume_rel_error, w + "volume_rel_error");
        expect_bits(x.mesh_volume, y.mesh_volume, w + "mesh_volume");
        expect_bits(x.mesh_area, y.mesh_area, w + "mesh_area");
        expect_bits(x.mesh_volume_rel_error, y.mesh_volume_rel_error, w + "mesh_volume_rel_error");
    }
    EXPECT_EQ(a.descriptors, b.descriptors) << w;
    expect_bits(a.normalized_coefficients, b.normalized_coefficients, w + "normalized");
    for (size_t k = 0; k < 9; ++k) {
        expect_bits(a.normalize_rotation[k], b.normalize_rotation[k], w + "R");
        expect_bits(a.normalize_parameter_rotation[k], b.normalize_parameter_rotation[k], w + "Q");
    }
    for (size_t k = 0; k < 3; ++k) {
        expect_bits(a.normalize_translation[k], b.normalize_translation[k], w + "t");
        expect_bits(a.ellipsoid_axes[k], b.ellipsoid_axes[k], w + "axes");
    }
    expect_bits(a.shape_scale, b.shape_scale, w + "scale");
    EXPECT_EQ(a.kernel.computed, b.kernel.computed) << w;
    EXPECT_EQ(a.kernel.star_shaped, b.kernel.star_shaped) << w;
    EXPECT_EQ(a.kernel.voxels, b.kernel.voxels) << w;
    EXPECT_EQ(a.kernel.boundary_voxels, b.kernel.boundary_voxels) << w;
    EXPECT_EQ(a.kernel.half_spaces, b.kernel.half_spaces) << w;
    EXPECT_EQ(a.kernel.early_removed, b.kernel.early_removed) << w;
    EXPECT_EQ(a.kernel.applied, b.kernel.applied) << w;
    EXPECT_EQ(a.kernel.radial_flips, b.kernel.radial_flips) << w;
    EXPECT_EQ(a.kernel.repaired_vertices, b.kernel.repaired_vertices) << w;
    for (int k = 0; k < 3; ++k) {
        expect_bits(a.kernel.centre_index[k], b.kernel.centre_index[k], w + "centre_index");
        expect_bits(a.kernel.centre[k], b.kernel.centre[k], w + "centre");
    }
    EXPECT_EQ(a.kernel_runs, b.kernel_runs) << w;
    ASSERT_EQ(a.timings.size(), b.timings.size()) << w;
    for (size_t i = 0; i < a.timings.size(); ++i) {
        EXPECT_EQ(a.timings[i].stage, b.timings[i].stage) << w;
        expect_bits(a.timings[i].seconds, b.timings[i].seconds, w + "seconds");
        EXPECT_EQ(a.timings[i].record_bytes, b.timings[i].record_bytes) << w;
        EXPECT_EQ(a.timings[i].peak_rss_bytes, b.timings[i].peak_rss_bytes) << w;
    }
}

template <class F>
std::string io_error_of(F&& f) {
    try {
        f();
    } catch (const engine::IoError& e) {
        return e.what();
    }
    return "(no IoError)";
}

const std::string kConfig = "[param]\nmethod = \"auto\"\n[sh]\ndegree = 12\n";

TEST(StoreTest, round_trip_is_bit_identical) {
    const fs::path path = temp_dir("round_trip") / "store.h5";
    const std::vector<ObjectRecord> records = {done_record("alpha", 500, 8, 1),
                                               failed_record("broken"),
                                               done_record("gamma", 1733, 12, 2)};
    {
        StoreWriter w(path.string(), kConfig, false);
        for (const auto& r : records) w.append(r);
        w.close();
    }
    const StoreReader reader(path.string());
    EXPECT_EQ(reader.format_version(), kStoreFormatVersion);
    EXPECT_EQ(reader.config_toml(), kConfig);
    EXPECT_EQ(reader.software_version(), VOXSPHERE_VERSION);
    EXPECT_EQ(reader.created().size(), 20u) << reader.created();  // 2024-01-02T03:04:05Z
    const auto& index = reader.index();
    ASSERT_EQ(index.size(), 3u);
    EXPECT_EQ(index[0].id, "alpha");
    EXPECT_EQ(index[1].id, "broken");
    EXPECT_EQ(index[2].id, "gamma");
    EXPECT_EQ(index[0].status, "done");
    EXPECT_EQ(index[1].status, "failed");
    EXPECT_EQ(index[1].reason, records[1].reason);
    EXPECT_EQ(index[1].failed_stage, "topology");
    EXPECT_EQ(index[1].vertices, 0);
    EXPECT_EQ(index[1].triangles, 0);
    EXPECT_EQ(index[1].sh_degree, -1);
    EXPECT_EQ(index[0].vertices, 500);
    EXPECT_EQ(index[0].triangles, 996);
    EXPECT_EQ(index[2].vertex_offset, 500);
    EXPECT_EQ(index[2].triangle_offset, 996);
    EXPECT_EQ(index[2].coefficient_offset, 81);
    EXPECT_EQ(index[2].coefficient_count, 169);
    EXPECT_EQ(index[2].sh_degree, 12);
    EXPECT_DOUBLE_EQ(index[0].total_seconds, 0.01 + 0.25 + 1.5);
    EXPECT_EQ(index[2].reconstruction.size(), 3u);
    EXPECT_EQ(index[2].reconstruction[2].degree, 12);
    EXPECT_EQ(index[0].metrics.area_distortion, 0.123);
    // alpha (seed 1) has ring_edge flags, gamma (seed 2) none.
    ASSERT_FALSE(records[0].surface.ring_edge.empty());
    ASSERT_TRUE(records[2].surface.ring_edge.empty());
    EXPECT_EQ(index[0].ring_edge_count, index[0].ring_count);
    EXPECT_EQ(index[0].ring_edge_count,
              static_cast<int64_t>(records[0].surface.ring.neighbors.size()));
    EXPECT_EQ(index[1].ring_edge_count, 0);
    EXPECT_EQ(index[2].ring_edge_count, 0);
    EXPECT_EQ(index[2].ring_edge_offset, index[0].ring_edge_count);
    EXPECT_GT(index[2].ring_count, 0);
    EXPECT_EQ(index[0].midpoint_vertices, 4);
    EXPECT_EQ(index[1].midpoint_vertices, 0);
    EXPECT_EQ(index[2].midpoint_vertices, 7);
    for (const auto& r : records) expect_same(r, reader.read_object(r.id));
    // Reading in another order gives the same records (slices, not sequential state).
    expect_same(records[2], reader.read_object("gamma"));
    expect_same(records[0], reader.read_object("alpha"));
    EXPECT_EQ(reader.find("broken"), 1);
    EXPECT_EQ(reader.find("nope"), -1);
    try {
        (void)reader.read_object("x");
        ADD_FAILURE() << "no InvalidInput";
    } catch (const engine::InvalidInput& e) {
        EXPECT_EQ(std::string(e.what()), path.string() + ": no object 'x'");
    }
}

TEST(StoreTest, descriptor_matrix_rows_follow_the_index) {
    // The first object failed (no descriptors): the matrix is created with the second object
    // and the first row back-filled with NaN.
    const fs::path path = temp_dir("descriptors") / "store.h5";
    {
        StoreWriter w(path.string(), kConfig, false);
        w.append(failed_record("first_failed"));
        w.append(done_record("a", 100, 4, 3));
        w.append(failed_record("middle_failed"));
        w.append(done_record("b", 100, 4, 4));
        ObjectRecord bad = done_record("c", 100, 4, 5);
        bad.descriptors.push_back(1.0f);  // 7 ≠ 6
        EXPECT_THROW(w.append(bad), engine::InvalidInput);
        w.close();
    }
    const DescriptorMatrixReader m(path.string(), 4);
    ASSERT_EQ(m.rows(), 4);
    ASSERT_EQ(m.dimension(), 6);
    EXPECT_GE(m.chunk_rows(), 64);
    std::vector<float> all(24);
    m.read(0, 4, all.data());
    for (int k = 0; k < 6; ++k) {
        EXPECT_TRUE(std::isnan(all[static_cast<size_t>(k)]));
        EXPECT_EQ(all[static_cast<size_t>(6 + k)], 3.0f + 0.125f * static_cast<float>(k));
        EXPECT_TRUE(std::isnan(all[static_cast<size_t>(12 + k)]));
        EXPECT_EQ(all[static_cast<size_t>(18 + k)], 4.0f + 0.125f * static_cast<float>(k));
    }
    EXPECT_THROW(m.read(3, 2, all.data()), engine::IoError);
    const StoreReader reader(path.string());
    EXPECT_TRUE(reader.read_object("first_failed").descriptors.empty());
    EXPECT_EQ(reader.read_object("b").descriptors.size(), 6u);

    // A matrix file of write_descriptor_matrix reads back as written.
    const fs::path file = temp_dir("descriptors") / "matrix.h5";
    std::vector<float> data(3000 * 5);
    for (size_t i = 0; i < data.size(); ++i) data[i] = static_cast<float>(i) * 0.5f;
    write_descriptor_matrix(file.string(), data, 5);
    const DescriptorMatrixReader f(file.string());
    ASSERT_EQ(f.rows(), 3000);
    ASSERT_EQ(f.dimension(), 5);
    std::vector<float> back(data.size());
    f.read(0, 1000, back.data());
    f.read(1000, 2000, back.data() + 5000);
    EXPECT_EQ(back, data);
    EXPECT_THROW(write_descriptor_matrix(file.string(), data, 7), engine::InvalidInput);
    // A store without descriptors has a 0 × 0 matrix.
    const fs::path none = temp_dir("descriptors") / "none.h5";
    {
        StoreWriter w(none.string(), kConfig, false);
        w.append(failed_record("x"));
    }
    const DescriptorMatrixReader empty(none.string(), 1);
    EXPECT_EQ(empty.rows(), 0);
    EXPECT_EQ(empty.dimension(), 0);
}

TEST(StoreTest, empty_store_opens_and_keeps_a_large_config) {
    const fs::path path = temp_dir("empty") / "empty.h5";
    std::string config;  // beyond HDF5's 64 KiB limit for attributes stored in the header
    for (int i = 0; i < 5000; ++i) config += "key_" + std::to_string(i) + " = \"välue\"\n";
    ASSERT_GT(config.size(), 70'000u);
    { StoreWriter w(path.string(), config, false); }
    const StoreReader reader(path.string());
    EXPECT_TRUE(reader.index().empty());
    EXPECT_EQ(reader.config_toml(), config);
    EXPECT_THROW((void)reader.read_object("a"), engine::InvalidInput);
}

TEST(StoreTest, refuses_missing_file) {
    const std::string path = (temp_dir("missing") / "none.h5").string();
    EXPECT_EQ(io_error_of([&] { StoreReader r(path); }), path + ": no such file");
}

TEST(StoreTest, refuses_text_file) {
    const std::string path = (temp_dir("text") / "text.h5").string();
    std::ofstream(path) << "this is not HDF5\n";
    EXPECT_EQ(io_error_of([&] { StoreReader r(path); }), path + ": not an HDF5 file");
}

TEST(StoreTest, refuses_hdf5_without_format) {
    const std::string path = (temp_dir("plain") / "plain.h5").string();
    const hid_t f = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    ASSERT_GE(f, 0);
    const hid_t g = H5Gcreate2(f, "/index", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    ASSERT_GE(g, 0);
    H5Gclose(g);
    H5Fclose(f);
    EXPECT_EQ(io_error_of([&] { StoreReader r(path); }),
              path + ": not a voxsphere store (no format attribute)");
}

void set_format_version(const std::string& path, int32_t v) {
    const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    ASSERT_GE(f, 0);
    const hid_t a = H5Aopen(f, "format_version", H5P_DEFAULT);
    ASSERT_GE(a, 0);
    ASSERT_GE(H5Awrite(a, H5T_NATIVE_INT32, &v), 0);
    H5Aclose(a);
    H5Fclose(f);
}

TEST(StoreTest, refuses_newer_and_older_format_versions) {
    const std::string path = (temp_dir("newer") / "newer.h5").string();
    {
        StoreWriter w(path, kConfig, false);
        w.append(done_record("a", 50, 3, 3));
    }
    const std::string current = std::to_string(kStoreFormatVersion);
    set_format_version(path, 99);
    EXPECT_EQ(io_error_of([&] { StoreReader r(path); }),
              path + ": store format version 99 is newer than this voxsphere (" + current + ")");
    set_format_version(path, 1);
    EXPECT_EQ(io_error_of([&] { StoreReader r(path); }),
              path + ": store format version 1 is older than this voxsphere reads (" +
                  std::to_string(kOldestReadableStoreVersion) +
                  "); run again with --overwrite to rewrite it");
}

TEST(StoreTest, partial_index_row_is_ignored) {
    // An append interrupted while writing the index leaves some columns one row longer: the
    // objects are the rows present in every column.
    const std::string path = (temp_dir("partial") / "partial.h5").string();
    {
        StoreWriter w(path, kConfig, false);
        w.append(done_record("a", 50, 3, 3));
        w.append(done_record("b", 60, 3, 4));
    }
    const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    ASSERT_GE(f, 0);
    const hid_t d = H5Dopen2(f, "/index/label", H5P_DEFAULT);
    ASSERT_GE(d, 0);
    const hsize_t three = 3;
    ASSERT_GE(H5Dset_extent(d, &three), 0);
    H5Dclose(d);
    H5Fclose(f);
    const StoreReader r(path);
    ASSERT_EQ(r.index().size(), 2u);
    EXPECT_EQ(r.index()[1].id, "b");
    EXPECT_EQ(r.read_object("b").surface.vertex_count(), 60);
}

TEST(StoreTest, overwrite_semantics) {
    const std::string path = (temp_dir("overwrite") / "s.h5").string();
    {
        StoreWriter w(path, kConfig, false);
        w.append(done_record("a", 50, 3, 3));
    }
    EXPECT_EQ(io_error_of([&] { StoreWriter w(path, kConfig, false); }),
              path + ": exists (use --overwrite)");
    EXPECT_EQ(StoreReader(path).index().size(), 1u);  // untouched
    {
        StoreWriter w(path, "new", true);
        w.append(done_record("b", 60, 3, 4));
        w.append(done_record("c", 70, 3, 5));
    }
    const StoreReader r(path);
    ASSERT_EQ(r.index().size(), 2u);
    EXPECT_EQ(r.index()[0].id, "b");
    EXPECT_EQ(r.config_toml(), "new");
}

TEST(StoreTest, unwritable_folder_names_path_and_reason) {
    const fs::path dir = temp_dir("unwritable");
    std::ofstream(dir / "somefile") << "x";
    const std::string path = (dir / "somefile" / "x.h5").string();
    const std::string msg = io_error_of([&] { StoreWriter w(path, kConfig, false); });
    EXPECT_EQ(msg, path + ": cannot create store: Not a directory");
}

TEST(StoreTest, disk_full_says_so) {
    // /dev/full accepts open() and fails every write with ENOSPC. Opened with overwrite (which
    // truncates through HDF5, never unlinks).
    if (!fs::exists("/dev/full")) GTEST_SKIP() << "no /dev/full";
    const std::string msg = io_error_of([&] { StoreWriter w("/dev/full", kConfig, true); });
    EXPECT_NE(msg.find("/dev/full: "), std::string::npos) << msg;
    EXPECT_NE(msg.find("write failed (disk full?)"), std::string::npos) << msg;
    EXPECT_TRUE(fs::exists("/dev/full"));
}

TEST(StoreTest, duplicate_id_and_bad_shapes_are_invalid_input) {
    const std::string path = (temp_dir("dup") / "s.h5").string();
    StoreWriter w(path, kConfig, false);
    w.append(done_record("a", 50, 3, 3));
    EXPECT_THROW(w.append(done_record("a", 50, 3, 3)), engine::InvalidInput);
    ObjectRecord bad = done_record("b", 50, 3, 3);
    bad.surface.vertices.pop_back();
    EXPECT_THROW(w.append(bad), engine::InvalidInput);
    ObjectRecord bad_edge = done_record("d", 50, 3, 3);
    bad_edge.surface.ring_edge.pop_back();  // one flag short of the ring
    try {
        w.append(bad_edge);
        ADD_FAILURE() << "no InvalidInput";
    } catch (const engine::InvalidInput& e) {
        EXPECT_EQ(std::string(e.what()),
                  path + ": object 'd': surface.ring_edge has " +
                      std::to_string(bad_edge.surface.ring.neighbors.size() - 1) +
                      " values, ring has " +
                      std::to_string(bad_edge.surface.ring.neighbors.size()));
    }
    w.append(done_record("c", 50, 3, 3));  // still usable
    w.close();
    EXPECT_EQ(StoreReader(path).index().size(), 2u);
}

TEST(StoreTest, many_objects_have_consistent_offsets) {
    const fs::path path = temp_dir("many") / "many.h5";
    std::mt19937_64 rng(42);
    std::uniform_int_distribution<int32_t> size(10, 400);
    std::vector<ObjectRecord> records;
    const auto t0 = std::chrono::steady_clock::now();
    {
        StoreWriter w(path.string(), kConfig, false);
        for (int i = 0; i < 200; ++i) {
            ObjectRecord r = i % 17 == 5 ? failed_record("obj" + std::to_string(i))
                                         : done_record("obj" + std::to_string(i), size(rng),
                                                       i % 4 + 2, uint64_t(i));
            w.append(r);
            if (i % 50 == 0) records.push_back(std::move(r));
        }
    }
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("[ store    ] 200 small objects appended in %.3f s, file %.2f MiB\n", seconds,
                double(fs::file_size(path)) / (1 << 20));
    const StoreReader reader(path.string());
    const auto& index = reader.index();
    ASSERT_EQ(index.size(), 200u);
    IndexRow next;  // expected offsets of the next row
    for (size_t i = 0; i < index.size(); ++i) {
        const IndexRow& r = index[i];
        ASSERT_EQ(r.id, "obj" + std::to_string(i));
        EXPECT_EQ(r.vertex_offset, next.vertex_offset) << i;
        EXPECT_EQ(r.triangle_offset, next.triangle_offset) << i;
        EXPECT_EQ(r.quad_offset, next.quad_offset) << i;
        EXPECT_EQ(r.coefficient_offset, next.coefficient_offset) << i;
        EXPECT_EQ(r.ring_offset, next.ring_offset) << i;
        EXPECT_EQ(r.ring_offsets_offset, next.ring_offsets_offset) << i;
        EXPECT_EQ(r.ring_edge_offset, next.ring_edge_offset) << i;
        EXPECT_EQ(r.sphere_offset, next.sphere_offset) << i;
        EXPECT_EQ(r.timing_offset, next.timing_offset) << i;
        EXPECT_EQ(r.recon_offset, next.recon_offset) << i;
        if (r.status == "done") {
            EXPECT_EQ(r.triangles, 2 * r.vertices - 4);
            EXPECT_EQ(r.sphere_count, r.vertices);
            EXPECT_EQ(r.theta_count, r.vertices);
            EXPECT_EQ(r.ring_offsets_count, r.vertices + 1);
            EXPECT_EQ(r.ring_edge_count, i % 2 == 1 ? r.ring_count : 0) << i;
            EXPECT_EQ(r.coefficient_count, (r.sh_degree + 1) * (r.sh_degree + 1));
        } else {
            EXPECT_EQ(r.vertices, 0);
            EXPECT_EQ(r.coefficient_count, 0);
        }
        next.vertex_offset += r.vertices;
        next.triangle_offset += r.triangles;
        next.quad_offset += r.quads;
        next.coefficient_offset += r.coefficient_count;
        next.ring_offset += r.ring_count;
        next.ring_offsets_offset += r.ring_offsets_count;
        next.ring_edge_offset += r.ring_edge_count;
        next.sphere_offset += r.sphere_count;
        next.timing_offset += r.timing_count;
        next.recon_offset += r.recon_count;
    }
    for (const auto& r : records) expect_same(r, reader.read_object(r.id));

    if (std::system("command -v h5ls > /dev/null 2>&1") == 0) {
        const std::string cmd = "h5ls -r '" + path.string() + "' > /dev/null";
        EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
    }
}

TEST(StoreTest, large_object_round_trip) {
    // Timing of this append belongs in a benchmark, not here; this checks that a 100k-vertex
    // object after a small one comes back whole.
    const fs::path path = temp_dir("large") / "large.h5";
    const ObjectRecord big = done_record("big", 100'000, 20, 9);
    StoreWriter w(path.string(), kConfig, false);
    w.append(done_record("small", 100, 3, 1));
    w.append(big);
    w.close();
    const ObjectRecord back = StoreReader(path.string()).read_object("big");
    expect_same(big, back);
}

}  // namespace
}  // namespace voxsphere::io
