// The fidelity measures in the store: the stretch columns and the held-back reconstruction
// errors round-trip, read as absent (NaN, null in inspect --json) from stores of format
// version 9, which had neither, and such a store is read but not appended to.
#include <gtest/gtest.h>

#if __has_include(<hdf5.h>)
#include <hdf5.h>
#else
#include <hdf5/serial/hdf5.h>
#endif

#include <bit>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "engine/errors.h"
#include "io/store.h"
#include "tests/apps/store_resume_helpers.h"
#include "tests/helpers.h"

namespace fs = std::filesystem;

namespace voxsphere::io {
namespace {

constexpr const char* kConfig = "[sh]\ndegree = 12\n";

engine::ObjectRecord fidelity_record(const std::string& id, double l2) {
    engine::ObjectRecord r;
    r.id = id;
    r.source = "/data/" + id + ".nii.gz";
    r.status = engine::ObjectStatus::done;
    r.method = "convex";
    r.surface.vertices = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
    r.surface.triangles = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3};
    r.sphere = r.surface.vertices;
    r.metrics.flips = 0;
    r.metrics.area_distortion = 0.0625;
    r.metrics.stretch_l2 = l2;
    r.metrics.stretch_linf = 3.0 * l2 + 1.0 / 3.0;
    for (const int32_t degree : {5, 12}) {
        engine::ReconstructionError e;
        e.degree = degree;
        e.rms = 0.5 / degree;
        e.rms_voxels = 0.25 / degree;
        e.heldback_rms = 0.75 / degree;
        e.heldback_max = 2.0 / 3.0 + degree;
        e.heldback_rms_voxels = 0.375 / degree;
        e.heldback_max_voxels = 1.0 / 3.0 + degree;
        r.reconstruction.push_back(e);
    }
    r.timings = {{"load", 0.01, 100, 1 << 20}};
    return r;
}

fs::path store_path(const std::string& name) {
    return voxsphere::testing::scratch_dir("store_fidelity_test") / (name + ".h5");
}

void write_store(const fs::path& path) {
    StoreWriter w(path.string(), kConfig, true);
    w.append(fidelity_record("a", 1.0625));
    w.append(fidelity_record("b", 1.5));
    w.close();
}

/// The store as format version 9 wrote it: without the stretch columns and the held-back
/// datasets.
void make_version_9(const fs::path& path) {
    const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    ASSERT_GE(f, 0);
    for (const char* name : {"/index/stretch_l2", "/index/stretch_linf",
                             "/reconstruction/heldback_rms", "/reconstruction/heldback_max",
                             "/reconstruction/heldback_rms_voxels",
                             "/reconstruction/heldback_max_voxels"})
        ASSERT_GE(H5Ldelete(f, name, H5P_DEFAULT), 0) << name;
    const int32_t version = 9;
    const hid_t a = H5Aopen(f, "format_version", H5P_DEFAULT);
    ASSERT_GE(a, 0);
    ASSERT_GE(H5Awrite(a, H5T_NATIVE_INT32, &version), 0);
    H5Aclose(a);
    H5Fclose(f);
}

void expect_bits(double a, double b, const char* what) {
    EXPECT_EQ(std::bit_cast<uint64_t>(a), std::bit_cast<uint64_t>(b)) << what << ": " << a
                                                                      << " vs " << b;
}

TEST(StoreFidelityTest, stretch_and_heldback_errors_round_trip) {
    const fs::path path = store_path("round_trip");
    write_store(path);
    const StoreReader reader(path.string());
    EXPECT_EQ(reader.format_version(), kStoreFormatVersion);
    for (const auto& [id, l2] : {std::pair{"a", 1.0625}, std::pair{"b", 1.5}}) {
        const auto want = fidelity_record(id, l2);
        for (const auto& rec : {reader.read_object(id), reader.read_object(id, false)}) {
            expect_bits(rec.metrics.stretch_l2, want.metrics.stretch_l2, "stretch_l2");
            expect_bits(rec.metrics.stretch_linf, want.metrics.stretch_linf, "stretch_linf");
            ASSERT_EQ(rec.reconstruction.size(), 2u);
            for (size_t k = 0; k < 2; ++k) {
                const auto &got = rec.reconstruction[k], &w = want.reconstruction[k];
                EXPECT_EQ(got.degree, w.degree);
                expect_bits(got.rms, w.rms, "rms");
                expect_bits(got.heldback_rms, w.heldback_rms, "heldback_rms");
                expect_bits(got.heldback_max, w.heldback_max, "heldback_max");
                expect_bits(got.heldback_rms_voxels, w.heldback_rms_voxels, "heldback_rms_voxels");
                expect_bits(got.heldback_max_voxels, w.heldback_max_voxels, "heldback_max_voxels");
            }
        }
    }
}

TEST(StoreFidelityTest, version_9_store_reads_with_the_new_figures_absent) {
    const fs::path path = store_path("version9");
    write_store(path);
    make_version_9(path);
    {
        const StoreReader reader(path.string());
        EXPECT_EQ(reader.format_version(), 9);
        ASSERT_EQ(reader.index().size(), 2u);
        const auto rec = reader.read_object("b");
        EXPECT_EQ(rec.metrics.area_distortion, 0.0625);  // the columns it had
        EXPECT_TRUE(std::isnan(rec.metrics.stretch_l2));
        EXPECT_TRUE(std::isnan(rec.metrics.stretch_linf));
        ASSERT_EQ(rec.reconstruction.size(), 2u);
        EXPECT_EQ(rec.reconstruction[1].rms, 0.5 / 12);
        EXPECT_TRUE(std::isnan(rec.reconstruction[1].heldback_rms));
        EXPECT_TRUE(std::isnan(rec.reconstruction[1].heldback_max_voxels));
    }
    // Appending to it would leave columns of different lengths: refused.
    try {
        StoreWriter w(path.string(), StoreWriter::AppendExisting{});
        ADD_FAILURE() << "appended to a version 9 store";
    } catch (const engine::IoError& e) {
        EXPECT_EQ(std::string(e.what()),
                  path.string() + ": store format version 9 is older than this voxsphere " +
                      "appends to (" + std::to_string(kStoreFormatVersion) +
                      "); run again with --overwrite to rewrite it");
    }
}

TEST(InspectFidelityTest, json_has_the_new_figures_and_null_where_a_store_lacks_them) {
    const fs::path current = store_path("inspect_current");
    const fs::path old = store_path("inspect_old");
    write_store(current);
    write_store(old);
    make_version_9(old);
    const auto rows = voxsphere::testing::inspect_rows(current.string());
    ASSERT_EQ(rows.size(), 2u);
    const auto& b = rows.at("b");
    EXPECT_EQ(b.at("stretch_l2").get<double>(), 1.5);
    EXPECT_EQ(b.at("stretch_linf").get<double>(), 4.5 + 1.0 / 3.0);
    EXPECT_EQ(b.at("heldback_rms_L12").get<double>(), 0.75 / 12);
    EXPECT_EQ(b.at("heldback_max_L12").get<double>(), 2.0 / 3.0 + 12);
    EXPECT_EQ(b.at("heldback_rms_voxels_L5").get<double>(), 0.375 / 5);
    EXPECT_EQ(b.at("heldback_max_voxels_L5").get<double>(), 1.0 / 3.0 + 5);
    const auto old_rows = voxsphere::testing::inspect_rows(old.string());
    ASSERT_EQ(old_rows.size(), 2u);
    const auto& ob = old_rows.at("b");
    EXPECT_EQ(ob.at("reconstruction_rms_L12").get<double>(), 0.5 / 12);
    for (const char* key : {"stretch_l2", "stretch_linf", "heldback_rms_L12", "heldback_max_L12",
                            "heldback_rms_voxels_L5", "heldback_max_voxels_L5"})
        EXPECT_TRUE(ob.at(key).is_null()) << key << " = " << ob.at(key);
    // The table says "-" for them.
    const auto table = voxsphere::testing::shell(std::string(VOXSPHERE_BINARY) + " inspect " +
                                                 old.string());
    EXPECT_EQ(table.code, 0) << table.out;
    EXPECT_NE(table.out.find("stretch"), std::string::npos) << table.out;
}

}  // namespace
}  // namespace voxsphere::io
