// End-to-end tests of the voxsphere executable: demo, run, inspect --json, export, exit codes.
#include <gtest/gtest.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <sys/wait.h>

#include "engine/phantoms.h"
#include "io/image_io.h"
#include "tests/apps/store_resume_helpers.h"
#include "tests/helpers.h"

namespace fs = std::filesystem;

namespace {

using Result = voxsphere::testing::ShellResult;

Result run(const std::string& args) {
    return voxsphere::testing::shell(std::string(VOXSPHERE_BINARY) + " " + args);
}

std::map<std::string, nlohmann::json> inspect(const std::string& store) {
    return voxsphere::testing::inspect_rows(store);
}

fs::path temp_dir(const std::string& name) {
    // The pid keeps concurrent runs of the suite (other checkouts, CI) out of each other's way.
    const fs::path d = fs::temp_directory_path() /
                       ("voxsphere_cli_test_" + std::to_string(::getpid()) + "_" + name);
    fs::remove_all(d);
    fs::create_directories(d);
    return d;
}

}  // namespace

TEST(CliTest, demo_runs_every_phantom) {
    const auto dir = temp_dir("demo");
    // The demo's report is tested in report_slow_test (pictures take a while); here it is off.
    const auto r = run("demo --quiet --no-report --out " + dir.string());
    ASSERT_TRUE(r.code == 0 || r.code == 3) << r.out;
    EXPECT_FALSE(fs::exists(dir / "report"));
    for (const char* id : {"ellipsoid", "cube_concavity", "bar", "bent_bar", "protrusions"})
        EXPECT_TRUE(fs::exists(dir / "phantoms" / (std::string(id) + ".nii.gz"))) << id;
    const auto rows = inspect((dir / "demo.h5").string());
    ASSERT_EQ(rows.size(), 5u);
    for (const auto& [id, j] : rows) {
        SCOPED_TRACE(id);
        for (const char* key : {"status", "method", "vertices", "triangles", "flips",
                                "area_distortion", "area_ratio_min", "area_ratio_max",
                                "length_distortion"})
            EXPECT_TRUE(j.contains(key)) << key;
    }
    // The bar: the harmonic maps of the ellipsoid and the cube with the concavity are
    // bijective; elongated phantoms may cluster but must be reported, not hidden.
    for (const char* id : {"ellipsoid", "cube_concavity"}) {
        const auto& j = rows.at(id);
        EXPECT_EQ(j["status"], "done") << j.dump();
        EXPECT_EQ(j["flips"], 0) << id;
        EXPECT_NEAR(j["spherical_area_sum"].get<double>(), 4 * M_PI, 1e-6) << id;
    }
    EXPECT_NE(r.out.find("cube_concavity"), std::string::npos) << "metrics table printed";
}

TEST(CliTest, export_gives_matching_surface_and_sphere) {
    const auto dir = temp_dir("export");
    ASSERT_EQ(run("demo --quiet --no-report --out " + dir.string()).code == 1, false);
    const auto store = (dir / "demo.h5").string();
    for (const char* format : {"ply", "obj"}) {
        const auto out = dir / format;
        const auto r = run("export " + store + " ellipsoid --what surface,sphere,reconstruction," +
                           "coefficients --degree 10 --format " + format + " --out-dir " +
                           out.string());
        ASSERT_EQ(r.code, 0) << r.out;
        const auto surface = out / (std::string("ellipsoid.surface.") + format);
        const auto sphere = out / (std::string("ellipsoid.sphere.") + format);
        EXPECT_TRUE(fs::exists(out / (std::string("ellipsoid.reconstruction_L10.") + format)));
        EXPECT_TRUE(fs::exists(out / "ellipsoid.coefficients.csv"));
        const std::string check = "python3 " + std::string(VOXSPHERE_SOURCE_DIR) +
                                  "/scripts/check_export.py " + surface.string() + " " +
                                  sphere.string() + " --max-flips 0";
        EXPECT_EQ(std::system(check.c_str()), 0) << check;
    }
    // An unknown id and a failed export give exit code 1 with a message.
    const auto bad = run("export " + store + " nosuch --out-dir " + (dir / "x").string());
    EXPECT_EQ(bad.code, 1);
    EXPECT_NE(bad.out.find("nosuch"), std::string::npos) << bad.out;
}

TEST(CliTest, starshaped_run_stores_and_exports_the_kernel) {
    const auto dir = temp_dir("starshaped");
    ASSERT_NE(run("demo --quiet --no-report --out " + dir.string()).code, 1);
    const auto phantoms = dir / "phantoms";
    const auto store = (dir / "star.h5").string();
    const auto r = run("run " + (phantoms / "ellipsoid.nii.gz").string() + " " +
                       (phantoms / "cube_concavity.nii.gz").string() + " --out " + store +
                       " --quiet --set param.method=starshaped --set optimize.enabled=false");
    EXPECT_NE(r.code, 1) << r.out;
    const auto rows = inspect(store);
    const auto& e = rows.at("ellipsoid");
    EXPECT_EQ(e["status"], "done") << e.dump();
    EXPECT_EQ(e["method"], "starshaped");
    EXPECT_EQ(e["star_shaped"], true);
    EXPECT_EQ(e["flips"], 0);
    EXPECT_EQ(e["radial_flips"], 0);
    const auto kernel_voxels = e["kernel_voxels"].get<int64_t>();
    EXPECT_GT(kernel_voxels, 0);
    // The demo's cube has a pit with parallel walls in a face: no kernel (Theorem 1).
    const auto& c = rows.at("cube_concavity");
    EXPECT_EQ(c["status"], "failed");
    EXPECT_EQ(c["star_shaped"], false);
    EXPECT_NE(c["reason"].get<std::string>().find("not star-shaped"), std::string::npos);

    const auto out = dir / "export";
    const auto x = run("export " + store + " ellipsoid --what kernel --out-dir " + out.string());
    ASSERT_EQ(x.code, 0) << x.out;
    std::ifstream csv(out / "ellipsoid.kernel.csv");
    std::string line;
    std::getline(csv, line);
    EXPECT_EQ(line, "i,j,k");
    int64_t lines = 0;
    double mean[3] = {0, 0, 0};
    int lo[3] = {1 << 30, 1 << 30, 1 << 30};
    while (std::getline(csv, line)) {
        int v[3] = {0, 0, 0};
        ASSERT_EQ(std::sscanf(line.c_str(), "%d,%d,%d", &v[0], &v[1], &v[2]), 3) << line;
        for (int a = 0; a < 3; ++a) mean[a] += v[a], lo[a] = std::min(lo[a], v[a]);
        ++lines;
    }
    EXPECT_EQ(lines, kernel_voxels);
    for (int a = 0; a < 3; ++a)
        EXPECT_NEAR(mean[a] / static_cast<double>(lines),
                    e["kernel_centre_index"][a].get<double>(), 1e-9);
    const auto mask = voxsphere::io::read_label_image((out / "ellipsoid.kernel.nii.gz").string());
    EXPECT_EQ(std::count(mask.labels.begin(), mask.labels.end(), 1), kernel_voxels);
    // The phantom has spacing 1, origin 0: the cropped mask's origin is its lowest index.
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(mask.frame.origin[a], lo[a], 1e-9);
    // A harmonic object has no kernel to export.
    const auto h = run("export " + (dir / "demo.h5").string() +
                       " ellipsoid --what kernel --out-dir " + out.string());
    EXPECT_EQ(h.code, 1);
    EXPECT_NE(h.out.find("no kernel"), std::string::npos) << h.out;
}

TEST(CliTest, run_level_errors_exit_1_with_one_line) {
    const auto dir = temp_dir("errors");
    auto r = run("run /nonexistent/case01.nii.gz --out " + (dir / "s.h5").string());
    EXPECT_EQ(r.code, 1);
    EXPECT_NE(r.out.find("/nonexistent/case01.nii.gz"), std::string::npos) << r.out;
    r = run("run x.nii --out y.h5 --set nosuch.key=1");
    EXPECT_EQ(r.code, 1);
    EXPECT_NE(r.out.find("nosuch.key"), std::string::npos) << r.out;
    r = run("run --bogus-flag");
    EXPECT_EQ(r.code, 2);
    r = run("inspect " + (dir / "missing.h5").string());
    EXPECT_EQ(r.code, 1);
}

TEST(CliTest, bad_objects_become_failure_records) {
    const auto dir = temp_dir("objects");
    // An unreadable file and a good phantom in one run: one failure record, one result.
    const auto good = dir / "good";
    ASSERT_EQ(run("demo --quiet --no-report --out " + good.string()).code == 1, false);
    { std::ofstream(dir / "broken.nii.gz") << "this is not an image"; }
    const auto store = (dir / "s.h5").string();
    const auto r = run("run --quiet " + (dir / "broken.nii.gz").string() + " " +
                       (good / "phantoms" / "ellipsoid.nii.gz").string() + " --out " + store);
    EXPECT_EQ(r.code, 3) << r.out;
    const auto rows = inspect(store);
    ASSERT_EQ(rows.size(), 2u);
    EXPECT_EQ(rows.at("broken")["status"], "failed");
    EXPECT_NE(rows.at("broken")["reason"].get<std::string>().find("broken.nii.gz"),
              std::string::npos);
    EXPECT_EQ(rows.at("ellipsoid")["status"], "done");
    // Rerunning with the same config resumes: nothing is recomputed (the failed object is
    // finished too), the store is unchanged.
    const auto again = run("run " + (dir / "broken.nii.gz").string() + " " +
                           (good / "phantoms" / "ellipsoid.nii.gz").string() + " --out " + store);
    EXPECT_EQ(again.code, 3) << again.out;  // the skipped failure record still counts
    EXPECT_NE(again.out.find("0 done, 0 failed, 2 already in the store (1 of them failed)"),
              std::string::npos) << again.out;
    const auto after = inspect(store);
    ASSERT_EQ(after.size(), 2u);
    EXPECT_EQ(after.at("ellipsoid").dump(), rows.at("ellipsoid").dump());
    // Another config into the same store is refused, naming the store and the way out.
    const auto other = run("run --quiet " + (good / "phantoms" / "ellipsoid.nii.gz").string() +
                           " --out " + store + " --set descriptors.degree=8");
    EXPECT_EQ(other.code, 1);
    EXPECT_NE(other.out.find(store + ": holds results of another config"), std::string::npos)
        << other.out;
    EXPECT_NE(other.out.find("--new-experiment"), std::string::npos) << other.out;
}

TEST(CliTest, real_hippocampus_end_to_end) {
    const auto hippo = voxsphere::testing::shared_data("niivue-demo-images/hippo.nii.gz");
    if (hippo.empty()) GTEST_SKIP() << "../shared/data absent";
    const auto dir = temp_dir("hippo");
    const auto store = (dir / "h.h5").string();
    const auto r = run("run --quiet " + hippo + " --out " + store);
    EXPECT_EQ(r.code, 0) << r.out;
    const auto rows = inspect(store);
    ASSERT_EQ(rows.size(), 1u);
    const auto& j = rows.begin()->second;
    EXPECT_EQ(j["status"], "done") << j.dump();
    EXPECT_GT(j["vertices"].get<int64_t>(), 100);
}

TEST(CliTest, label_maps_binary_labels_and_manifests) {
    const auto dir = temp_dir("labels");
    // A label map with three boxes: labels 2, 3 and 7.
    auto image = voxsphere::engine::make_binary_image({30, 12, 12}, [](auto x, auto y, auto z) {
        return y >= 2 && y < 10 && z >= 2 && z < 10 && ((x >= 2 && x < 8) || (x >= 11 && x < 17) ||
                                                        (x >= 20 && x < 28));
    });
    for (int64_t x = 0; x < 30; ++x)
        for (int64_t z = 0; z < 12; ++z)
            for (int64_t y = 0; y < 12; ++y) {
                auto& v = image.labels[image.frame.linear(x, y, z)];
                if (v != 0) v = x < 10 ? 2 : x < 19 ? 3 : 7;
            }
    const auto path = (dir / "atlas.nii.gz").string();
    voxsphere::io::write_label_image(image, path);

    auto ids = [&](const std::string& args) {
        const auto store = (dir / "s.h5").string();
        const auto r = run("run --quiet --overwrite " + args + " --out " + store);
        EXPECT_TRUE(r.code == 0 || r.code == 3) << r.out;
        std::vector<std::string> out;
        for (const auto& [id, j] : inspect(store)) out.push_back(id + ":" + j["status"].get<std::string>());
        return out;
    };
    EXPECT_EQ(ids(path), (std::vector<std::string>{"atlas_label2:done", "atlas_label3:done",
                                                   "atlas_label7:done"}));
    EXPECT_EQ(ids(path + " --labels 3,9"),
              (std::vector<std::string>{"atlas_label3:done", "atlas_label9:failed"}));
    // --binary: all non-zero voxels are one object; here three boxes, the largest kept.
    EXPECT_EQ(ids(path + " --binary"), (std::vector<std::string>{"atlas:done"}));
    // A manifest: relative paths, a label with an id, a label without, metadata ignored.
    {
        std::ofstream m(dir / "m.csv");
        m << "path,label,id,site\natlas.nii.gz,7,case7,A\natlas.nii.gz,2,,B\n";
    }
    EXPECT_EQ(ids((dir / "m.csv").string()),
              (std::vector<std::string>{"atlas_label2:done", "case7:done"}));
    // Duplicate ids in one run: the second object fails with the reason.
    {
        std::ofstream m(dir / "dup.csv");
        m << "path,label,id\natlas.nii.gz,7,x\natlas.nii.gz,2,x\n";
    }
    const auto store = (dir / "dup.h5").string();
    const auto r = run("run --quiet " + (dir / "dup.csv").string() + " --out " + store);
    EXPECT_EQ(r.code, 1) << r.out;  // the store refuses a second record with the same id
    EXPECT_NE(r.out.find("duplicate"), std::string::npos) << r.out;
}

TEST(CliTest, query_finds_the_object_itself_and_export_writes_icosphere_reconstructions) {
    const auto dir = temp_dir("query");
    ASSERT_NE(run("demo --quiet --no-report --out " + dir.string()).code, 1);
    const auto store = (dir / "demo.h5").string();
    const auto rows = inspect(store);
    size_t done = 0;
    for (const auto& [id, j] : rows) done += j["status"] == "done" ? 1 : 0;
    ASSERT_GE(done, 3u);

    // A file that is already in the store, run again through the store's config: itself first,
    // at distance ≈ 0 (the pipeline is deterministic: measured exactly 0).
    const auto input = (dir / "phantoms" / "bent_bar.nii.gz").string();
    auto r = run("query " + store + " --input " + input + " -k 10 --json");
    ASSERT_EQ(r.code, 0) << r.out;
    std::vector<nlohmann::json> hits;
    std::istringstream lines(r.out);
    for (std::string line; std::getline(lines, line);)
        if (!line.empty() && line[0] == '{') hits.push_back(nlohmann::json::parse(line));
    ASSERT_EQ(hits.size(), done);  // k = 10 > objects: every done object once
    EXPECT_EQ(hits[0]["id"], "bent_bar");
    EXPECT_EQ(hits[0]["rank"], 1);
    EXPECT_LT(hits[0]["distance"].get<double>(), 1e-6 * hits[1]["distance"].get<double>());
    EXPECT_NE(hits[0]["source"].get<std::string>().find("bent_bar"), std::string::npos);
    for (size_t i = 1; i < hits.size(); ++i)
        EXPECT_GE(hits[i]["distance"].get<double>(), hits[i - 1]["distance"].get<double>());

    // The approximate index (few objects: 2 lists, both probed) gives the same first hit.
    r = run("index " + store + " --nlist 2");
    ASSERT_EQ(r.code, 0) << r.out;
    r = run("query " + store + " --input " + input + " -k 3 --json --approximate --nprobe 2");
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("\"id\":\"bent_bar\""), std::string::npos) << r.out;
    EXPECT_EQ(r.out.find("\"id\":\"bent_bar\""), r.out.find("\"id\"")) << r.out;
    EXPECT_EQ(run("query " + store + " --id ellipsoid --approximate --metric cosine").code, 1);

    // By id, table output, cosine.
    r = run("query " + store + " --id ellipsoid -k 2 --metric cosine");
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("1     ellipsoid"), std::string::npos) << r.out;

    // Errors: unknown id, missing file, neither --id nor --input.
    r = run("query " + store + " --id nosuch");
    EXPECT_EQ(r.code, 1);
    EXPECT_NE(r.out.find("nosuch"), std::string::npos) << r.out;
    r = run("query " + store + " --input " + (dir / "missing.nii.gz").string());
    EXPECT_EQ(r.code, 1);
    EXPECT_NE(r.out.find("missing.nii.gz"), std::string::npos) << r.out;
    EXPECT_EQ(run("query " + store).code, 2);

    // export --what reconstruction: the icosphere mesh of the store's level (5: 10242
    // vertices) or of --level.
    const auto out = dir / "rec";
    r = run("export " + store + " ellipsoid --what reconstruction --degree 8 --out-dir " +
            out.string());
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("icosphere level 5"), std::string::npos) << r.out;
    auto header = [](const fs::path& p) {
        std::ifstream in(p);
        std::string all, line;
        for (int i = 0; i < 12 && std::getline(in, line); ++i) all += line + "\n";
        return all;
    };
    EXPECT_NE(header(out / "ellipsoid.reconstruction_L8.ply").find("element vertex 10242"),
              std::string::npos);
    r = run("export " + store + " ellipsoid --what reconstruction --degree 8 --level 2 "
            "--out-dir " + out.string());
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(header(out / "ellipsoid.reconstruction_L8.ply").find("element vertex 162"),
              std::string::npos);

    // stats: one object per source, so each group's mean shape is that object in its
    // ellipsoid frame; a rigid motion keeps the volume of its degree-20 reconstruction up to the
    // icosphere's discretization (the rotated parameterization puts the mesh vertices at other
    // surface points): measured 4.8e-6 relative for the ellipsoid at level 5.
    const auto stats_dir = dir / "stats";
    r = run("stats " + store + " --group-by source --json --out-dir " + stats_dir.string());
    ASSERT_EQ(r.code, 0) << r.out;
    std::map<std::string, nlohmann::json> groups;
    std::istringstream glines(r.out);
    for (std::string line; std::getline(glines, line);)
        if (!line.empty() && line[0] == '{') {
            auto j = nlohmann::json::parse(line);
            groups[j["group"].get<std::string>()] = j;
        }
    ASSERT_EQ(groups.size(), done);
    const double volume = rows.at("ellipsoid")["mesh_volume_L20"].get<double>();
    EXPECT_NEAR(groups.at("ellipsoid")["mean_volume"].get<double>(), volume, 1e-4 * volume);
    EXPECT_TRUE(fs::exists(stats_dir / "source_ellipsoid.mean_L20.ply"));
    EXPECT_TRUE(fs::exists(stats_dir / "source_ellipsoid.mean.coefficients.csv"));
    // By method: auto's choices (harmonic, convex, ...) partition the objects.
    r = run("stats " + store + " --group-by method --json");
    ASSERT_EQ(r.code, 0) << r.out;
    std::istringstream mlines(r.out);
    size_t grouped = 0;
    for (std::string line; std::getline(mlines, line);)
        if (!line.empty() && line[0] == '{') {
            const auto j = nlohmann::json::parse(line);
            EXPECT_EQ(j["group"], rows.at(j["ids"][0].get<std::string>())["method"]);
            grouped += j["objects"].get<size_t>();
        }
    EXPECT_EQ(grouped, done) << r.out;
}

// Topology repair (issue #9): a torus is repaired by default, recorded in inspect --json, and
// export --what repair writes the repaired mask and its changes; repair.mode=off fails it.
TEST(CliTest, torus_is_repaired_recorded_and_exported) {
    const auto dir = temp_dir("repair");
    // Square ring, section 3×3, hole 4×4; origin 0 and spacing 1: physical = index.
    const auto image = voxsphere::engine::make_binary_image({14, 14, 7}, [](auto x, auto y, auto z) {
        const bool in = x >= 2 && x <= 11 && y >= 2 && y <= 11 && z >= 2 && z <= 4;
        return in && !(x >= 5 && x <= 8 && y >= 5 && y <= 8);
    });
    const auto path = (dir / "torus.nii.gz").string();
    voxsphere::io::write_label_image(image, path);
    const auto store = (dir / "r.h5").string();
    const auto r = run("run --quiet " + path + " --out " + store + " --set param.method=harmonic");
    ASSERT_EQ(r.code, 0) << r.out;
    const auto j = inspect(store).at("torus");
    EXPECT_EQ(j["status"], "done") << j.dump();
    EXPECT_EQ(j["flips"], 0);
    EXPECT_EQ(j["repair_mode"], "minimal");
    EXPECT_EQ(j["repair_handles_before"], 1);
    EXPECT_EQ(j["repair_voxels_before"], 252);
    EXPECT_EQ(j["repair_voxels_removed"], 9);  // one 3×3 cross-section (tests/stages/repair_test)
    EXPECT_EQ(j["repair_voxels_added"], 0);
    EXPECT_EQ(j["voxels"], 243);
    EXPECT_NEAR(j["repair_dice"].get<double>(), 2.0 * 243 / (252 + 243), 1e-12);

    const auto out = dir / "export";
    const auto x = run("export " + store + " torus --what repair --out-dir " + out.string());
    ASSERT_EQ(x.code, 0) << x.out;
    const auto mask = voxsphere::io::read_label_image((out / "torus.repaired.nii.gz").string());
    EXPECT_EQ(std::count(mask.labels.begin(), mask.labels.end(), 1), 243);
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(mask.frame.origin[a], 2.0, 1e-9);
    std::ifstream csv(out / "torus.repair_changes.csv");
    std::string line;
    std::getline(csv, line);
    EXPECT_EQ(line, "i,j,k,change");
    int64_t removed = 0;
    while (std::getline(csv, line)) {
        int v[4] = {0, 0, 0, 0};
        ASSERT_EQ(std::sscanf(line.c_str(), "%d,%d,%d,%d", &v[0], &v[1], &v[2], &v[3]), 4);
        EXPECT_EQ(v[3], -1);
        EXPECT_NE(image.labels[image.frame.linear(v[0], v[1], v[2])], 0);  // was object
        // Back in the repaired mask's frame (its lowest index is (2, 2, 2)): now background.
        EXPECT_EQ(mask.labels[mask.frame.linear(v[0] - 2, v[1] - 2, v[2] - 2)], 0);
        ++removed;
    }
    EXPECT_EQ(removed, 9);

    const auto strict = (dir / "strict.h5").string();
    const auto s = run("run --quiet " + path + " --out " + strict +
                       " --set param.method=harmonic --set repair.mode=off");
    EXPECT_EQ(s.code, 1) << s.out;  // every object (the one) failed
    const auto f = inspect(strict).at("torus");
    EXPECT_EQ(f["status"], "failed");
    EXPECT_NE(f["reason"].get<std::string>().find("genus 1"), std::string::npos) << f.dump();
    const auto none = run("export " + strict + " torus --what repair --out-dir " + out.string());
    EXPECT_EQ(none.code, 1);
}
