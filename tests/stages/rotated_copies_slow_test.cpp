// Real objects of ../shared/data and copies of them rotated by random angles (nearest-neighbour
// resampling of the voxel mask, in plain C++) and translated by fractions of a voxel: their
// descriptors agree within a tolerance, and in a store of all objects each copy's nearest
// neighbours are its siblings (the original and the other copies) before any other object.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <map>
#include <random>

#include "engine/config.h"
#include "io/image_io.h"
#include "io/store.h"
#include "stages/extract.h"
#include "stages/pipeline.h"
#include "stages/search.h"
#include "tests/helpers.h"

using namespace voxsphere;

namespace {

constexpr const char* kImage =
    "bioimage-notebooks-platynereis/Platynereis_tp7_channel1_rescaled_256x256x103_gt.tif";
/// Compact cells of the image (genus 0 under 6-connectivity, STATS.tsv), 860 to 5200 voxels.
constexpr int64_t kSources[] = {1, 5, 30};
constexpr int64_t kOthers[] = {12, 21, 26, 32, 33, 36};
constexpr int kCopies = 3;

/// The object `label` of `image` rotated by `r` about its centroid and shifted by `shift`
/// voxels, resampled by nearest neighbour on a grid with a margin (binary image, label 1).
engine::LabelImage rotated_copy(const engine::LabelImage& image, int64_t label,
                                const Eigen::Matrix3d& r, const Eigen::Vector3d& shift) {
    const auto& f = image.frame;
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    double n = 0.0, radius = 0.0;
    for (int64_t z = 0; z < f.size[2]; ++z)
        for (int64_t y = 0; y < f.size[1]; ++y)
            for (int64_t x = 0; x < f.size[0]; ++x)
                if (image.labels[static_cast<size_t>(f.linear(x, y, z))] == label) {
                    c += Eigen::Vector3d(double(x), double(y), double(z));
                    n += 1.0;
                }
    c /= n;
    for (int64_t z = 0; z < f.size[2]; ++z)
        for (int64_t y = 0; y < f.size[1]; ++y)
            for (int64_t x = 0; x < f.size[0]; ++x)
                if (image.labels[static_cast<size_t>(f.linear(x, y, z))] == label)
                    radius = std::max(radius,
                                      (Eigen::Vector3d(double(x), double(y), double(z)) - c).norm());
    const auto side = static_cast<int64_t>(2.0 * radius + 12.0);
    engine::LabelImage out;
    out.frame.size = {side, side, side};
    out.labels.assign(static_cast<size_t>(side * side * side), 0);
    const Eigen::Vector3d centre = Eigen::Vector3d::Constant(0.5 * double(side - 1)) + shift;
    for (int64_t z = 0; z < side; ++z)
        for (int64_t y = 0; y < side; ++y)
            for (int64_t x = 0; x < side; ++x) {
                const Eigen::Vector3d s =
                    r.transpose() * (Eigen::Vector3d(double(x), double(y), double(z)) - centre) + c;
                const auto sx = static_cast<int64_t>(std::lround(s.x()));
                const auto sy = static_cast<int64_t>(std::lround(s.y()));
                const auto sz = static_cast<int64_t>(std::lround(s.z()));
                if (sx < 0 || sy < 0 || sz < 0 || sx >= f.size[0] || sy >= f.size[1] ||
                    sz >= f.size[2])
                    continue;
                if (image.labels[static_cast<size_t>(f.linear(sx, sy, sz))] == label)
                    out.labels[static_cast<size_t>(out.frame.linear(x, y, z))] = 1;
            }
    return out;
}

double relative_l2(const std::vector<float>& a, const std::vector<float>& b) {
    double d = 0.0, n = 0.0;
    for (size_t i = 0; i < a.size(); ++i) {
        d += (double(a[i]) - b[i]) * (double(a[i]) - b[i]);
        n += double(a[i]) * a[i];
    }
    return std::sqrt(d / n);
}

}  // namespace

TEST(RotatedCopiesSlowTest, copies_have_close_descriptors_and_find_their_siblings_first) {
    const auto path = voxsphere::testing::shared_data(kImage);
    if (path.empty()) GTEST_SKIP() << "../shared/data absent (" << kImage << ")";
    const engine::LabelImage image = io::read_label_image(path);
    // The rotation-invariant singular values of degrees 1..10, no scaling: compared by plain l2
    // (the default aligned descriptors need their sign patterns: descriptor_space_test and the
    // retrieval benchmark's rotated copies).
    engine::Config config;
    config.descriptors.kind = "singular_values";
    std::mt19937_64 rng(2026);
    std::normal_distribution<double> normal;
    std::uniform_real_distribution<double> uniform(-3.0, 3.0);

    struct Entry {
        std::string id;
        int64_t group;  ///< source label, or −label for the other objects
        engine::ObjectRecord record;
    };
    std::vector<Entry> entries;
    // Returns the failure reason ("" when done).
    auto add = [&](const std::string& id, int64_t group, const engine::LabelImage& img,
                   int64_t label) -> std::string {
        Entry e{id, group, {}};
        e.record.id = id;
        e.record.source = path;
        e.record.label = label;
        try {
            stages::run_pipeline(img, label, config, e.record);
        } catch (const std::exception& x) {
            return x.what();
        }
        e.record.status = engine::ObjectStatus::done;
        entries.push_back(std::move(e));
        return "";
    };
    int resampled_non_genus0 = 0;
    for (int64_t label : kSources) {
        ASSERT_EQ(add("label" + std::to_string(label), label, image, label), "") << label;
        for (int k = 0; k < kCopies; ++k) {
            // Nearest-neighbour resampling can join two boundary sheets into a handle (a real
            // property of rotated voxel masks, not of the descriptors): such a copy is not
            // genus 0 and is redrawn with other angles (counted, at most 5 tries).
            std::string reason = "not tried";
            for (int attempt = 0; attempt < 5 && !reason.empty(); ++attempt) {
                const Eigen::Quaterniond q(normal(rng), normal(rng), normal(rng), normal(rng));
                const Eigen::Vector3d shift(uniform(rng), uniform(rng), uniform(rng));
                reason = add("label" + std::to_string(label) + "_copy" + std::to_string(k), label,
                             rotated_copy(image, label, q.normalized().toRotationMatrix(), shift),
                             1);
                if (!reason.empty()) {
                    ++resampled_non_genus0;
                    std::printf("label %lld copy %d redrawn: %s\n", static_cast<long long>(label),
                                k, reason.c_str());
                }
            }
            ASSERT_EQ(reason, "") << label;
        }
    }
    for (int64_t label : kOthers)
        ASSERT_EQ(add("label" + std::to_string(label), -label, image, label), "") << label;
    EXPECT_LE(resampled_non_genus0, kCopies * 3);

    // Descriptor agreement: relative L2 difference between each copy and its original.
    // Nearest-neighbour resampling moves the boundary by up to √3/2 voxel, i.e. several percent
    // of these cells' radius (6–11 voxels), and the sphere map of the copy is a different map;
    // measured 0.014–0.022 (9 copies). The tolerance 0.05 is about twice the largest value;
    // the search below shows that this is still closer than any other cell.
    std::map<int64_t, const Entry*> original;
    for (const auto& e : entries)
        if (e.group > 0 && e.id.find("_copy") == std::string::npos) original[e.group] = &e;
    for (const auto& e : entries) {
        if (e.group <= 0 || e.id.find("_copy") == std::string::npos) continue;
        const double d = relative_l2(original[e.group]->record.descriptors, e.record.descriptors);
        std::printf("%s: relative descriptor difference %.4f\n", e.id.c_str(), d);
        EXPECT_LT(d, 0.05) << e.id;
    }

    // A store of all objects; each copy's kCopies nearest others are its siblings.
    const auto store = (voxsphere::testing::scratch_dir("rotated_copies") / "all.h5").string();
    {
        io::StoreWriter w(store, engine::to_toml(config), true);
        for (const auto& e : entries) w.append(e.record);
    }
    const io::DescriptorMatrixReader matrix(store);
    ASSERT_EQ(matrix.rows(), static_cast<int64_t>(entries.size()));
    for (size_t i = 0; i < entries.size(); ++i) {
        const auto& e = entries[i];
        if (e.group <= 0) continue;
        stages::SearchOptions o;
        o.k = kCopies + 1;  // itself and its kCopies siblings
        for (auto metric : {stages::Metric::l2, stages::Metric::cosine}) {
            o.metric = metric;
            const auto found = stages::exact_knn(
                matrix.rows(), matrix.dimension(),
                [&](int64_t first, int64_t count, float* out) { matrix.read(first, count, out); },
                e.record.descriptors, o);
            ASSERT_EQ(found.size(), static_cast<size_t>(kCopies + 1));
            EXPECT_EQ(found[0].row, static_cast<int64_t>(i)) << e.id;
            EXPECT_NEAR(found[0].distance, 0.0, 1e-6);  // l2: exactly 0; cosine: rounding
            for (const auto& n : found)
                EXPECT_EQ(entries[static_cast<size_t>(n.row)].group, e.group)
                    << e.id << ": neighbour " << entries[static_cast<size_t>(n.row)].id
                    << " before a sibling";
        }
    }
}
