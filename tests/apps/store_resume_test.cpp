// Crash safety and resume of `voxsphere run` (issue #8, DESIGN §4): SIGKILL at random moments,
// then resume, equals an uninterrupted run; a full disk stops the run and keeps what was
// committed; another config is refused or kept as an experiment; manifest metadata; MPI.
#include <gtest/gtest.h>
#include <sys/mount.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <thread>

#include "tests/apps/store_resume_helpers.h"
#include "tests/helpers.h"

namespace fs = std::filesystem;
using namespace voxsphere;
namespace vt = voxsphere::testing;
using vt::box_grid;
using vt::quick_config;
using vt::expect_same_objects;
using vt::read_all;
using vt::shell;

namespace {

fs::path dir_for(const std::string& name) { return vt::fresh_dir("store_resume", name); }

std::vector<std::string> run_args(const std::string& input, const std::string& store,
                                  std::vector<std::string> extra = {}) {
    std::vector<std::string> a{"run", input, "--out", store, "--threads", "2"};
    for (auto& s : quick_config()) a.push_back(s);
    for (auto& s : extra) a.push_back(s);
    return a;
}

std::string joined(const std::vector<std::string>& args) {
    std::string s = VOXSPHERE_BINARY;
    for (const auto& a : args) s += " '" + a + "'";
    return s;
}

std::string slurp(const fs::path& p) {
    std::ifstream in(p);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

}  // namespace

TEST(StoreResumeTest, killed_runs_resume_to_the_uninterrupted_store) {
    const fs::path dir = dir_for("kill");
    const std::string input = (dir / "boxes.nii.gz").string();
    io::write_label_image(box_grid(200, 7), input);
    const std::string ref = (dir / "ref.h5").string(), store = (dir / "killed.h5").string();

    const auto t0 = std::chrono::steady_clock::now();
    const int ref_code = vt::wait_child(vt::spawn(run_args(input, ref), (dir / "ref.log").string()));
    const double ref_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    ASSERT_TRUE(ref_code == 0 || ref_code == 3) << slurp(dir / "ref.log");
    const auto reference = read_all(ref);
    ASSERT_EQ(reference.size(), 200u);

    // Four kills at random moments of the run (seeded), each run resuming the previous one.
    std::mt19937_64 rng(11);
    int64_t committed_before = 0;
    for (int k = 0; k < 4; ++k) {
        const auto child = vt::spawn(run_args(input, store), (dir / "killed.log").string());
        ASSERT_GT(child.pid, 0);
        const double fraction = 0.1 + 0.4 * static_cast<double>(rng() % 1000) / 1000.0;
        std::this_thread::sleep_for(std::chrono::duration<double>(fraction * ref_seconds));
        ::kill(child.pid, SIGKILL);
        const int code = vt::wait_child(child);
        const bool finished = code != -SIGKILL;  // before the kill: nothing left to interrupt
        if (finished) {
            EXPECT_TRUE(code == 0 || code == 3) << code;
        }
        // The store opens, every committed object is whole, no object was committed twice.
        int64_t duplicates = -1;
        std::map<std::string, engine::ObjectRecord> now;
        ASSERT_NO_THROW(now = read_all(store, &duplicates)) << "after kill " << k;
        EXPECT_EQ(duplicates, 0) << "after kill " << k;
        EXPECT_GE(static_cast<int64_t>(now.size()), committed_before);
        for (const auto& [id, r] : now) {
            EXPECT_NE(r.status, engine::ObjectStatus::pending) << id;
            if (r.status == engine::ObjectStatus::done) {
                EXPECT_EQ(r.sphere.size(), r.surface.vertices.size()) << id;
                EXPECT_FALSE(r.coefficients.empty()) << id;
            }
        }
        committed_before = static_cast<int64_t>(now.size());
        if (finished) break;
    }
    // The last run completes the store and computes only what was missing.
    const auto last = shell(joined(run_args(input, store)));
    ASSERT_EQ(last.code, ref_code) << last.out;
    const std::string expect =
        ", " + std::to_string(committed_before) + " already in the store (";
    if (committed_before > 0) {
        EXPECT_NE(last.out.find(expect), std::string::npos) << last.out;
    }
    EXPECT_FALSE(fs::exists(io::parts_folder(store)));  // merged, parts deleted
    const io::StoreReader merged(store);
    EXPECT_EQ(merged.index().size(), 200u);  // the main file alone holds them all
    expect_same_objects(read_all(store), reference);
}

TEST(StoreResumeTest, other_config_is_refused_or_kept_as_an_experiment) {
    const fs::path dir = dir_for("experiments");
    const std::string input = (dir / "boxes.nii.gz").string();
    io::write_label_image(box_grid(6, 3), input);
    const std::string store = (dir / "s.h5").string();
    ASSERT_EQ(shell(joined(run_args(input, store))).code, 0);
    const auto refused = shell(joined(run_args(input, store, {"--set", "descriptors.degree=5"})));
    EXPECT_EQ(refused.code, 1);
    EXPECT_NE(refused.out.find(store + ": holds results of another config"), std::string::npos)
        << refused.out;
    const auto kept = shell(joined(run_args(input, store, {"--set", "descriptors.degree=5",
                                                           "--new-experiment", "deg5"})));
    EXPECT_EQ(kept.code, 0) << kept.out;
    const std::string experiment = io::experiment_path(store, "deg5");
    EXPECT_EQ(io::StoreReader(experiment).index().size(), 6u);
    EXPECT_EQ(io::StoreReader(store).index().size(), 6u);  // untouched
    EXPECT_EQ(io::experiments(store), std::vector<std::string>{"deg5"});
    const auto listing = shell(std::string(VOXSPHERE_BINARY) + " inspect " + store);
    EXPECT_NE(listing.out.find("experiments: deg5"), std::string::npos) << listing.out;
    // --overwrite replaces the store; a bad experiment name is refused.
    const auto bad = shell(joined(run_args(input, store, {"--new-experiment", "../x"})));
    EXPECT_EQ(bad.code, 1);
    EXPECT_NE(bad.out.find("experiment name"), std::string::npos) << bad.out;
    EXPECT_EQ(shell(joined(run_args(input, store, {"--set", "descriptors.degree=5",
                                                   "--overwrite"}))).code, 0);
    // A second writer of the same store at once is refused (the store's lock).
    const io::StoreLock held(store);
    const auto locked = shell(joined(run_args(input, store, {"--set", "descriptors.degree=5"})));
    EXPECT_EQ(locked.code, 1);
    EXPECT_NE(locked.out.find("another voxsphere process is writing this store"),
              std::string::npos) << locked.out;
}

TEST(StoreResumeTest, manifest_metadata_is_kept_and_duplicate_ids_are_rejected) {
    const fs::path dir = dir_for("manifest");
    io::write_label_image(box_grid(3, 5), (dir / "boxes.nii.gz").string());
    {
        std::ofstream m(dir / "m.csv");
        m << "path,label,id,site,age\n"
          << "boxes.nii.gz,1,a,\"Basel, CH\",41\n"
          << "boxes.nii.gz,2,b,Zurich,37\n"
          << "boxes.nii.gz,3,c,Zurich,52\n";
    }
    const std::string store = (dir / "s.h5").string();
    const auto r = shell(joined(run_args((dir / "m.csv").string(), store)));
    ASSERT_EQ(r.code, 0) << r.out;
    const auto rows = shell(std::string(VOXSPHERE_BINARY) + " inspect " + store + " --json");
    std::map<std::string, nlohmann::json> by_id;
    std::istringstream in(rows.out);
    for (std::string line; std::getline(in, line);)
        if (!line.empty() && line[0] == '{') {
            auto j = nlohmann::json::parse(line);
            by_id[j["id"]] = j;
        }
    ASSERT_EQ(by_id.size(), 3u) << rows.out;
    EXPECT_EQ(by_id["a"]["metadata"]["site"], "Basel, CH");
    EXPECT_EQ(by_id["a"]["metadata"]["age"], "41");
    EXPECT_EQ(by_id["c"]["metadata"]["site"], "Zurich");
    EXPECT_EQ(by_id["b"]["rank"], 0);
    EXPECT_FALSE(by_id["b"]["host"].get<std::string>().empty());
    // stats groups by a manifest column.
    const auto stats = shell(std::string(VOXSPHERE_BINARY) + " stats " + store +
                             " --group-by site --json");
    EXPECT_EQ(stats.code, 0) << stats.out;
    EXPECT_NE(stats.out.find("Zurich"), std::string::npos) << stats.out;
    EXPECT_NE(stats.out.find("Basel, CH"), std::string::npos) << stats.out;
    // The same id twice in a manifest: the run is refused before any work, naming both rows.
    {
        std::ofstream m(dir / "dup.csv");
        m << "path,label,id\nboxes.nii.gz,1,x\nboxes.nii.gz,2,y\nboxes.nii.gz,3,x\n";
    }
    const auto dup = shell(joined(run_args((dir / "dup.csv").string(), (dir / "d.h5").string())));
    EXPECT_EQ(dup.code, 1);
    EXPECT_NE(dup.out.find("dup.csv: row 4: duplicate id 'x' (also row 2)"), std::string::npos)
        << dup.out;
    EXPECT_FALSE(fs::exists(dir / "d.h5"));
}

TEST(StoreResumeTest, full_disk_stops_the_run_and_keeps_the_committed_objects) {
    const fs::path dir = dir_for("full");
    const std::string input = (dir / "boxes.nii.gz").string();
    io::write_label_image(box_grid(120, 9), input);
    const fs::path small = dir / "small";
    fs::create_directories(small);
    // A 4 MiB file system: room for the empty store and a few dozen objects, not for 120.
    if (::mount("tmpfs", small.c_str(), "tmpfs", 0, "size=4m") != 0)
        GTEST_SKIP() << "cannot mount a small tmpfs here (needs root): " << std::strerror(errno);
    struct Unmount {
        std::string path;
        ~Unmount() { ::umount2(path.c_str(), MNT_DETACH); }
    } unmount{small.string()};
    const std::string store = (small / "s.h5").string();
    const auto r = shell(joined(run_args(input, store)));
    EXPECT_EQ(r.code, 1) << r.out;
    EXPECT_NE(r.out.find(store + ": "), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("disk full"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("run the same command again"), std::string::npos) << r.out;
    // What was committed is whole; moved to a roomier disk, the run completes.
    int64_t duplicates = -1;
    const auto kept = read_all(store, &duplicates);
    EXPECT_EQ(duplicates, 0);
    EXPECT_GT(kept.size(), 0u);
    EXPECT_LT(kept.size(), 120u);
    const fs::path roomy = dir / "roomy";
    fs::create_directories(roomy);
    fs::copy(store, roomy / "s.h5");
    if (fs::exists(io::parts_folder(store)))
        fs::copy(io::parts_folder(store), roomy / "s.h5.parts");
    const auto resumed = shell(joined(run_args(input, (roomy / "s.h5").string())));
    EXPECT_TRUE(resumed.code == 0 || resumed.code == 3) << resumed.out;
    EXPECT_NE(resumed.out.find(std::to_string(kept.size()) + " already in the store"),
              std::string::npos) << resumed.out;
    EXPECT_EQ(io::StoreReader((roomy / "s.h5").string()).index().size(), 120u);
}

TEST(StoreResumeTest, two_mpi_ranks_give_the_single_process_store) {
    if (shell("command -v mpirun").code != 0) GTEST_SKIP() << "mpirun absent";
    const fs::path dir = dir_for("mpi");
    const std::string input = (dir / "boxes.nii.gz").string();
    io::write_label_image(box_grid(24, 13), input);
    const std::string one = (dir / "one.h5").string(), two = (dir / "two.h5").string();
    auto args = [&](const std::string& store) {
        auto a = run_args(input, store);
        a[5] = "1";  // --threads 1 in both: bit-for-bit equal objects
        return a;
    };
    ASSERT_EQ(shell(joined(args(one))).code, 0);
    const auto r = shell("mpirun -n 2 --allow-run-as-root --oversubscribe " + joined(args(two)));
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("by 2 ranks"), std::string::npos) << r.out;
    expect_same_objects(read_all(two), read_all(one));
    // One store file, and it records which rank computed what: both ranks took half.
    EXPECT_FALSE(fs::exists(io::parts_folder(two)));
    std::map<int, int> per_rank;
    for (const auto& row : io::StoreReader(two).index()) ++per_rank[row.rank];
    EXPECT_EQ(per_rank, (std::map<int, int>{{0, 12}, {1, 12}}));
}

TEST(StoreResumeTest, memory_limit_runs_objects_within_the_budget) {
    const fs::path dir = dir_for("memory");
    const std::string input = (dir / "boxes.nii.gz").string();
    io::write_label_image(box_grid(8, 17), input);
    // A budget smaller than any object: they run one at a time, all complete.
    const auto r = shell(joined(run_args(input, (dir / "s.h5").string(), {"--memory-limit", "1K"})));
    EXPECT_EQ(r.code, 0) << r.out;
    EXPECT_EQ(io::StoreReader((dir / "s.h5").string()).index().size(), 8u);
    const auto bad = shell(joined(run_args(input, (dir / "t.h5").string(), {"--memory-limit", "lots"})));
    EXPECT_EQ(bad.code, 1);
    EXPECT_NE(bad.out.find("--memory-limit: 'lots'"), std::string::npos) << bad.out;
}
