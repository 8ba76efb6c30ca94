// `voxsphere run` on every image of ../shared/data (label "slow": about 15 minutes on 2 cores):
// every object of STATS.tsv gets a stored result or a failure record with a reason, every object
// that STATS.tsv calls genus 0 under (6,26) is parameterized, and no other object is (strict:
// repair.mode = off; the few genus-0 objects without a manifold voxel-face surface are then run
// again with the default repair, which removes their pinch).
#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <sys/wait.h>

#include "tests/helpers.h"

namespace fs = std::filesystem;

namespace {

int run(const std::string& args, std::string* out = nullptr) {
    const std::string cmd = std::string(VOXSPHERE_BINARY) + " " + args;
    FILE* p = popen(cmd.c_str(), "r");
    if (p == nullptr) return -1;
    std::array<char, 65536> buf{};
    size_t n;
    while ((n = fread(buf.data(), 1, buf.size(), p)) > 0)
        if (out != nullptr) out->append(buf.data(), n);
    const int status = pclose(p);
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

/// The rows of `voxsphere inspect STORE --json` by object id (empty if inspect fails).
std::map<std::string, nlohmann::json> inspect_rows(const std::string& store) {
    std::map<std::string, nlohmann::json> rows;
    std::string json;
    if (run("inspect " + store + " --json", &json) != 0) return rows;
    std::istringstream lines(json);
    std::string line;
    while (std::getline(lines, line))
        if (!line.empty()) {
            auto j = nlohmann::json::parse(line);
            rows[j["id"].get<std::string>()] = j;
        }
    return rows;
}

std::string stem_of(const std::string& path) {
    std::string name = fs::path(path).filename().string();
    for (const char* ext : {".nii.gz", ".nii", ".nrrd", ".mnc", ".mgz", ".tif"}) {
        const std::string e = ext;
        if (name.size() > e.size() && name.compare(name.size() - e.size(), e.size(), e) == 0)
            return name.substr(0, name.size() - e.size());
    }
    return name;
}

}  // namespace

TEST(SharedDataSlowTest, every_object_has_a_result_or_a_reason) {
    const auto data = voxsphere::testing::shared_data("");
    const auto stats_path = voxsphere::testing::shared_data("STATS.tsv");
    if (data.empty() || stats_path.empty()) GTEST_SKIP() << "../shared/data absent";
    const fs::path dir = fs::temp_directory_path() / ("voxsphere_shared_data_test_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    fs::create_directories(dir);
    const auto store = (dir / "all.h5").string();
    std::string log;
    // repair.mode=off: the strict behaviour (tests/stages/repair_shared_data_slow_test.cpp
    // covers the repaired objects).
    const int code =
        run("run --quiet " + data + " --out " + store + " --set repair.mode=off 2>&1", &log);
    EXPECT_EQ(code, 3) << log.substr(0, 2000);  // completed, some objects failed

    auto rows = inspect_rows(store);
    ASSERT_FALSE(rows.empty()) << "inspect " << store << " failed";
    std::string line;

    // STATS.tsv: file, shape, spacing, label, …, chi6 (column 10), …, g0 (column 19).
    std::ifstream stats(stats_path);
    std::getline(stats, line);
    std::map<std::string, std::vector<std::pair<std::string, bool>>> by_file;  // label, g0
    std::map<std::string, std::string> path_of;  // stem → path relative to the data folder
    while (std::getline(stats, line)) {
        std::vector<std::string> cells;
        std::stringstream ss(line);
        std::string cell;
        while (std::getline(ss, cell, '\t')) cells.push_back(cell);
        ASSERT_GE(cells.size(), 22u);
        by_file[stem_of(cells[0])].push_back({cells[3], cells[18] == "1"});
        path_of[stem_of(cells[0])] = cells[0];
    }
    int64_t checked = 0, genus0 = 0, pinched = 0, tangled = 0, clean = 0, clean_in_bounds = 0;
    int64_t over_bound = 0;  // issue #5: param.method=auto keeps D_A ≤ 0.1
    std::map<std::string, int64_t> methods;
    std::vector<std::string> pinched_rows;  // manifest rows of the pinched genus-0 objects
    double clean_worst_da = 0.0;
    for (const auto& [stem, labels] : by_file) {
        // STATS.tsv binarizes this file (label 1 = all non-zero voxels), but it stores labels
        // 0–106 scaled into bytes; voxsphere reads the subfield labels back (io/minc_hdf5.cpp).
        if (stem == "hippocampus-subfields_model_model_labels") continue;
        for (const auto& [label, g0] : labels) {
            const std::string id = labels.size() == 1 && rows.count(stem) ? stem
                                                                          : stem + "_label" + label;
            SCOPED_TRACE(id);
            ASSERT_TRUE(rows.count(id)) << "no record";
            const auto& j = rows[id];
            ++checked;
            if (j["status"] == "failed") {
                const auto reason = j["reason"].get<std::string>();
                EXPECT_FALSE(reason.empty());
                // Known limitation: a background pocket that reaches the outside only through a
                // corner is genus 0 under (6,26) but has no manifold voxel-face surface; the
                // surface stage refuses it with the corner reason (8 such objects measured).
                const bool corner = reason.find("meet only at a corner") != std::string::npos;
                // Known limitation until the cluster/hierarchy methods land (issues #4, #5): a
                // few elongated objects whose harmonic map is badly tangled stay tangled.
                const bool flipped = reason.find("flipped triangles after optimization") !=
                                     std::string::npos;
                if (g0 && corner) {
                    ++pinched;
                    pinched_rows.push_back((fs::path(data) / path_of[stem]).string() + "," +
                                           label + "," + id);
                }
                else if (g0 && flipped) ++tangled;
                else EXPECT_FALSE(g0) << "a genus-0 object was refused: " << reason;
            } else {
                EXPECT_EQ(j["status"], "done");
                EXPECT_TRUE(g0) << "an object that is not genus 0 under (6,26) was accepted";
                // A stored map is bijective: no flips, and it covers the sphere once.
                EXPECT_EQ(j["flips"], 0);
                EXPECT_NEAR(j["spherical_area_sum"].get<double>(), 4 * M_PI, 1e-6);
                // Issue #3: objects whose harmonic map is an embedding without extreme clusters
                // meet DESIGN's bounds after optimization (most of them; measured below).
                if (j["initial_flips"] == 0 && j["initial_area_ratio_min"].get<double>() >= 1e-4) {
                    ++clean;
                    const double da = j["area_distortion"].get<double>();
                    clean_worst_da = std::max(clean_worst_da, da);
                    clean_in_bounds += da <= 0.05 && j["area_ratio_min"].get<double>() >= 0.3 &&
                                       j["area_ratio_max"].get<double>() <= 3.0;
                }
                ++genus0;
                ++methods[j["method"].get<std::string>()];
                if (j["area_distortion"].get<double>() > 0.1) {
                    ++over_bound;
                    std::printf("[ shared   ] %s: D_A %.3f (%s)\n", id.c_str(),
                                j["area_distortion"].get<double>(),
                                j.value("method_reason", std::string()).c_str());
                }
            }
        }
    }
    EXPECT_EQ(checked, 2787);
    EXPECT_LE(pinched, 8);
    // Issue #5's criterion: every genus-0 object mapped with 0 flips and D_A <= 0.1 by auto
    // (measured in session 10's CI dry run and session 11: 0 tangled, 0 over 0.1, max 0.094).
    EXPECT_EQ(tangled, 0);
    // measured 1,053 of 1,063 with the area-bound finish (888 without it)
    EXPECT_GE(static_cast<double>(clean_in_bounds), 0.95 * static_cast<double>(clean));
    EXPECT_EQ(over_bound, 0);  // see README (Results on ../shared/data)
    for (const auto& [method, count] : methods)
        std::printf("[ shared   ] method %s: %lld objects\n", method.c_str(),
                    static_cast<long long>(count));
    EXPECT_LE(clean_worst_da, 0.45);  // measured 0.36 (0.52 when a loaded machine hit the time budget)
    std::printf("[ shared   ] %lld objects checked, %lld parameterized, %lld genus-0 pinched, "
                "%lld still tangled; %lld of %lld clean harmonic maps within the bounds, worst "
                "D_A %.3f\n",
                static_cast<long long>(checked), static_cast<long long>(genus0),
                static_cast<long long>(pinched), static_cast<long long>(tangled),
                static_cast<long long>(clean_in_bounds), static_cast<long long>(clean),
                clean_worst_da);

    // The default repair (repair.mode = minimal) removes the pinch of those genus-0 objects
    // (mode "pinch": one voxel each, measured) and they are parameterized like the others.
    ASSERT_FALSE(pinched_rows.empty());
    const auto manifest = dir / "pinched.csv";
    {
        std::ofstream m(manifest);
        m << "path,label,id\n";
        for (const auto& row : pinched_rows) m << row << "\n";
    }
    const auto repaired_store = (dir / "pinched.h5").string();
    std::string log2;
    EXPECT_EQ(run("run --quiet " + manifest.string() + " --out " + repaired_store + " 2>&1", &log2),
              0)
        << log2.substr(0, 2000);
    const auto repaired_rows = inspect_rows(repaired_store);
    EXPECT_EQ(repaired_rows.size(), pinched_rows.size());
    int64_t pinched_done = 0;
    for (const auto& [id, j] : repaired_rows) {
        SCOPED_TRACE(id);
        EXPECT_EQ(j["status"], "done") << j.value("reason", std::string());
        if (j["status"] != "done") continue;
        ++pinched_done;
        EXPECT_EQ(j["repair_mode"], "pinch");
        EXPECT_EQ(j["flips"], 0);
        EXPECT_LE(j["repair_voxels_added"].get<int64_t>() + j["repair_voxels_removed"].get<int64_t>(),
                  4);  // measured 1 each
        std::printf("[ shared   ] pinched %s: D_A %.3f (%s)\n", id.c_str(),
                    j["area_distortion"].get<double>(), j["method"].get<std::string>().c_str());
    }
    EXPECT_EQ(pinched_done, static_cast<int64_t>(pinched_rows.size()));
}
