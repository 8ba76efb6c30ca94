#include "stages/untangle.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "engine/config.h"
#include "io/image_io.h"
#include "stages/metrics.h"
#include "stages/pipeline.h"
#include "tests/helpers.h"
#include "stages/optimize.h"
#include "tests/test_meshes.h"

using namespace voxsphere;
using stages::OptimizeOptions;
using stages::ReembedOptions;
using stages::ReembedWeights;

namespace {

/// The unit icosphere as the map of an ellipsoid surface (unequal target areas), with the half
/// of a cap of angular radius `radius` around `centre` that lies on the positive side of the
/// great circle through `centre` with normal `normal` folded over onto the other half (its
/// vertices reflected across that great circle): every triangle of the folded half is flipped
/// and lies on top of the other half.
struct Folded {
    test::TriMesh mesh;  ///< the surface (ellipsoid)
    std::vector<double> map;
};

Folded folded(int level, double radius, const std::array<double, 3>& centre,
              const std::array<double, 3>& normal) {
    Folded f;
    f.mesh = test::icosphere(level);
    f.map = f.mesh.vertices;
    for (size_t i = 0; i < f.map.size() / 3; ++i) {
        double* u = &f.map[3 * i];
        const double c = u[0] * centre[0] + u[1] * centre[1] + u[2] * centre[2];
        const double s = u[0] * normal[0] + u[1] * normal[1] + u[2] * normal[2];
        if (c > std::cos(radius) && s > 0.0)
            for (int k = 0; k < 3; ++k) u[k] -= 2.0 * s * normal[k];
    }
    for (size_t i = 0; i < f.mesh.vertices.size() / 3; ++i) {
        f.mesh.vertices[3 * i] *= 2.0;
        f.mesh.vertices[3 * i + 1] *= 1.3;
    }
    return f;
}

int64_t flips_of(const Folded& f, const std::vector<double>& map) {
    return stages::compute_map_metrics(f.mesh.vertices, f.mesh.triangles, map).flips;
}

const std::array<double, 3> kCentre{0.6, 0.0, 0.8};
const std::array<double, 3> kNormal{0.0, 1.0, 0.0};

}  // namespace

TEST(UntangleTest, a_folded_disk_is_re_embedded_without_flips) {
    for (const ReembedWeights weights :
         {ReembedWeights::uniform, ReembedWeights::mean_value, ReembedWeights::layout}) {
        Folded f = folded(4, 0.6, kCentre, kNormal);
        const int64_t before = flips_of(f, f.map);
        ASSERT_GT(before, 100);
        std::vector<double> map = f.map;
        ReembedOptions o;
        o.weights = weights;
        const auto r = stages::reembed_tangled_regions(f.mesh.vertices, f.mesh.triangles, map, o);
        EXPECT_EQ(r.flips_before, before);
        EXPECT_EQ(r.flips_after, 0) << stages::to_string(weights);
        EXPECT_EQ(flips_of(f, map), 0);
        EXPECT_GE(r.patches, 1);
        EXPECT_EQ(r.given_up, 0);
        const auto m = stages::compute_map_metrics(f.mesh.vertices, f.mesh.triangles, map);
        EXPECT_NEAR(m.spherical_area_sum, 4 * std::numbers::pi, 1e-9);
        // Only vertices near the fold moved: those outside the cap (with a margin of a few
        // rings) are where they were.
        int64_t moved_far = 0;
        for (size_t i = 0; i < map.size() / 3; ++i) {
            const double* u = &f.mesh.vertices[3 * i];
            const double r3 = std::hypot(u[0] / 2.0, u[1] / 1.3, u[2]);
            const double c = (u[0] / 2.0 * kCentre[0] + u[2] * kCentre[2]) / r3;
            if (c < std::cos(1.2))
                for (int k = 0; k < 3; ++k) moved_far += map[3 * i + k] != f.map[3 * i + k];
        }
        EXPECT_EQ(moved_far, 0);
    }
}

TEST(UntangleTest, a_flip_free_map_is_left_alone_and_a_hemisphere_fold_is_given_up) {
    Folded f = folded(3, 0.6, kCentre, kNormal);
    std::vector<double> map = f.mesh.vertices;  // the unit icosphere, before the stretch
    for (size_t i = 0; i < map.size() / 3; ++i) {
        map[3 * i] /= 2.0;
        map[3 * i + 1] /= 1.3;
    }
    const std::vector<double> same = map;
    auto r = stages::reembed_tangled_regions(f.mesh.vertices, f.mesh.triangles, map, {});
    EXPECT_EQ(r.flips_before, 0);
    EXPECT_EQ(r.regions, 0);
    EXPECT_EQ(map, same);
    // Every vertex with x > 0 reflected across x = 0: the fold's region is a hemisphere, which
    // no gnomonic patch holds; the map stays as it was (never more flips).
    for (size_t i = 0; i < map.size() / 3; ++i)
        if (map[3 * i] > 0.0) map[3 * i] = -map[3 * i];
    const std::vector<double> tangled = map;
    const int64_t before = flips_of(f, map);
    ASSERT_GT(before, 0);
    r = stages::reembed_tangled_regions(f.mesh.vertices, f.mesh.triangles, map, {});
    EXPECT_EQ(r.flips_before, before);
    EXPECT_EQ(r.flips_after, flips_of(f, map));
    EXPECT_LE(r.flips_after, before);
    EXPECT_GE(r.given_up, 1);
    for (size_t i = 0; i < map.size(); ++i)
        if (map[i] != tangled[i]) {
            // Only re-embedded patches move, and they leave no flip among their triangles.
            EXPECT_GT(r.patches, 0);
            break;
        }
}

TEST(UntangleTest, layout_weights_keep_a_map_of_geodesic_slivers_where_it_is_embedded) {
    // The flips of clustered (θ, φ) maps (README "Clusters"): triangles valid in the (θ, φ)
    // plane whose geodesic triangle is inverted, slivers wide in φ. Synthetic: the icosphere
    // with the band 1.0 < θ < 1.3 squeezed 500-fold in θ (rows of slivers whose great-circle
    // edges bulge poleward past their neighbours). The patches grow along the band past the
    // tangle: mean-value weights of the surface (the icosphere) pull the band's untangled
    // vertices back towards their icosphere places, layout weights only as far as the tangled
    // vertices among them (surface weights) drag them; both flip-free. Measured: 280 flips, a
    // patch of 956 vertices; largest move of an untangled vertex 0.135 and 0.093. (On the real
    // maps the difference is larger, README "Clusters": layout keeps a larger min ratio on 8 of
    // the 10 objects.)
    const test::TriMesh mesh = test::icosphere(4);
    std::vector<double> map = mesh.vertices;
    for (size_t i = 0; i < map.size() / 3; ++i) {
        double* u = &map[3 * i];
        const double theta = std::acos(std::clamp(u[2], -1.0, 1.0)), phi = std::atan2(u[1], u[0]);
        const double squeezed =
            theta < 1.0   ? theta
            : theta < 1.3 ? 1.0 + 0.002 * (theta - 1.0)
                          : 1.0006 + (theta - 1.3) * (std::numbers::pi - 1.0006) /
                                         (std::numbers::pi - 1.3);
        u[0] = std::sin(squeezed) * std::cos(phi);
        u[1] = std::sin(squeezed) * std::sin(phi);
        u[2] = std::cos(squeezed);
    }
    const auto flipped_at = [&](const std::vector<double>& m) {
        std::vector<char> at(m.size() / 3, 0);  // vertices of flipped triangles
        for (size_t t = 0; t < mesh.triangles.size() / 3; ++t) {
            const int32_t* c = &mesh.triangles[3 * t];
            const double* a = &m[3 * c[0]];
            const double* b = &m[3 * c[1]];
            const double* d = &m[3 * c[2]];
            const double det = a[0] * (b[1] * d[2] - b[2] * d[1]) -
                               a[1] * (b[0] * d[2] - b[2] * d[0]) +
                               a[2] * (b[0] * d[1] - b[1] * d[0]);
            if (!(det > 0.0))
                for (int k = 0; k < 3; ++k) at[c[k]] = 1;
        }
        return at;
    };
    const auto tangled = flipped_at(map);
    const int64_t before =
        stages::compute_map_metrics(mesh.vertices, mesh.triangles, map).flips;
    ASSERT_GT(before, 0);
    double moved[2] = {0.0, 0.0};  // largest move of a vertex of no flipped triangle
    int64_t patch[2] = {0, 0};
    for (int w = 0; w < 2; ++w) {
        std::vector<double> out = map;
        ReembedOptions o;
        o.weights = w == 0 ? ReembedWeights::mean_value : ReembedWeights::layout;
        const auto r = stages::reembed_tangled_regions(mesh.vertices, mesh.triangles, out, o);
        EXPECT_EQ(r.flips_after, 0) << stages::to_string(o.weights);
        EXPECT_EQ(stages::compute_map_metrics(mesh.vertices, mesh.triangles, out).flips, 0);
        patch[w] = r.moved_vertices;
        for (size_t i = 0; i < out.size() / 3; ++i)
            if (!tangled[i])
                moved[w] = std::max(moved[w], std::hypot(out[3 * i] - map[3 * i],
                                                         out[3 * i + 1] - map[3 * i + 1],
                                                         out[3 * i + 2] - map[3 * i + 2]));
    }
    EXPECT_GT(patch[1], before / 3);  // past the tangle's vertices
    EXPECT_LT(moved[1], moved[0]) << "layout " << moved[1] << ", mean value " << moved[0];
}

TEST(UntangleTest, weights_names_round_trip) {
    for (const ReembedWeights w :
         {ReembedWeights::uniform, ReembedWeights::mean_value, ReembedWeights::layout}) {
        ReembedWeights back = ReembedWeights::uniform;
        ASSERT_TRUE(stages::reembed_weights_from_string(stages::to_string(w), back));
        EXPECT_EQ(back, w);
    }
    ReembedWeights out = ReembedWeights::uniform;
    EXPECT_FALSE(stages::reembed_weights_from_string("tutte", out));
}

TEST(UntangleTest, rounds_map_real_objects_that_the_single_phase_left_tangled) {
    // Three repaired atlas labels whose maps the single untangle phase left with 4-6 flipped
    // triangles through every candidate of param.method = auto (session 9, README "The
    // optimizer"): with the default rounds (mu growth, re-embedding) all three map with 0 flips.
    // (A synthetic fold with target areas pushing against the pull, the first version of this
    // test, was untangled or not depending on the summation order of a dot product: the rounds
    // are not robust there, see README.) The single phase itself is no longer run here: since
    // session 11 it maps sym 09a label 89 through the hierarchy, since session 22 (flip tests by
    // engine::orientation, no longer fooled by rounding) average305 label 92 too, and label 11
    // in a build without FMA (the sanitizer build) but not with it — no fixed fact to assert.
    const std::string root = voxsphere::testing::shared_data("cobralab-atlases");
    if (root.empty()) GTEST_SKIP() << "../shared/data is absent";
    const std::pair<const char*, int64_t> objects[] = {
        {"mni_models_nifti_average305_t1_tal_lin_labels.nii.gz", 11},
        {"mni_models_nifti_average305_t1_tal_lin_labels.nii.gz", 92},
        {"mni_models_nifti_mni_icbm152_t1_tal_nlin_sym_09a_labels.nii.gz", 89}};
    for (const auto& [file, label] : objects) {
        const auto image = io::read_label_image(root + "/" + file);
        engine::Config config;  // defaults: auto, repair minimal, untangle_rounds 3
        config.sh.degree = 1;
        config.sh.error_degrees = {1};
        config.descriptors.enabled = false;
        ASSERT_GT(config.optimize.untangle_rounds, 0);
        engine::ObjectRecord r;
        ASSERT_NO_THROW(stages::run_pipeline(image, label, config, r)) << file << " " << label;
        EXPECT_EQ(r.metrics.flips, 0) << file << " " << label;
        EXPECT_NEAR(r.metrics.spherical_area_sum, 4 * std::numbers::pi, 1e-9);
    }
}

TEST(UntangleTest, without_rounds_the_untangle_phase_is_unchanged) {
    // untangle_rounds = 0 is the single untangle phase: growth and re-embedding do nothing.
    const Folded f = folded(4, 0.6, kCentre, kNormal);
    OptimizeOptions a;
    a.max_iterations = 200;
    OptimizeOptions b = a;
    b.untangle_weight_growth = 100.0;
    b.untangle_reembed = true;
    std::vector<double> ma = f.map, mb = f.map;
    const auto ra = stages::optimize_map(f.mesh.vertices, f.mesh.triangles, ma, a);
    const auto rb = stages::optimize_map(f.mesh.vertices, f.mesh.triangles, mb, b);
    EXPECT_EQ(ma, mb);
    EXPECT_EQ(ra.termination, rb.termination);
    EXPECT_EQ(ra.termination.find("re-embedded"), std::string::npos);
}
