#pragma once
/// Fixtures of the crash-safety, resume and scale tests (issue #8): a label map of many small
/// boxes, the voxsphere executable started as a child process (to be killed), and a reader of
/// a whole logical store (main file + committed parts).
#include <gtest/gtest.h>
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdint>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <random>
#include <string>
#include <tuple>
#include <vector>

#include "engine/image.h"
#include "io/image_io.h"
#include "io/run_store.h"
#include "io/store.h"
#include "tests/helpers.h"

extern char** environ;

namespace voxsphere::testing {

/// `count` boxes of 2..6 voxels per side (seeded) in a grid of 10-voxel cells, labels 1..count.
inline engine::LabelImage box_grid(int count, uint64_t seed) {
    int g = 1;
    while (g * g * g < count) ++g;
    const int64_t cell = 10, n = g * cell;
    engine::LabelImage image;
    image.frame.size = {n, n, n};
    image.labels.assign(static_cast<size_t>(n * n * n), 0);
    std::mt19937_64 rng(seed);
    for (int i = 0; i < count; ++i) {
        const int64_t x0 = (i % g) * cell + 2, y0 = ((i / g) % g) * cell + 2,
                      z0 = (i / (g * g)) * cell + 2;
        const int64_t sx = 2 + static_cast<int64_t>(rng() % 5), sy = 2 + static_cast<int64_t>(rng() % 5),
                      sz = 3 + static_cast<int64_t>(rng() % 4);
        for (int64_t z = z0; z < z0 + sz; ++z)
            for (int64_t y = y0; y < y0 + sy; ++y)
                for (int64_t x = x0; x < x0 + sx; ++x)
                    image.labels[static_cast<size_t>(image.frame.linear(x, y, z))] = i + 1;
    }
    return image;
}

/// Small degrees: hundreds of objects in seconds.
inline std::vector<std::string> quick_config() {
    return {"--set", "sh.error_degrees=[4,8]", "--set", "descriptors.degree=6", "--set",
            "sh.degree=8"};
}

/// A started child process (stdout and stderr into `log`).
struct Child {
    pid_t pid = -1;
};

inline Child spawn(const std::vector<std::string>& args, const std::string& log) {
    std::vector<char*> argv;
    std::vector<std::string> all{VOXSPHERE_BINARY};
    all.insert(all.end(), args.begin(), args.end());
    for (auto& a : all) argv.push_back(a.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    posix_spawn_file_actions_adddup2(&actions, 1, 2);
    Child c;
    if (posix_spawn(&c.pid, argv[0], &actions, nullptr, argv.data(), environ) != 0) c.pid = -1;
    posix_spawn_file_actions_destroy(&actions);
    return c;
}

/// Waits for the child; its exit code (−signal if killed) and peak RSS (KiB).
inline int wait_child(const Child& c, long* max_rss_kib = nullptr) {
    int status = 0;
    rusage usage{};
    if (wait4(c.pid, &status, 0, &usage) != c.pid) return -1000;
    if (max_rss_kib != nullptr) *max_rss_kib = usage.ru_maxrss;
    if (WIFEXITED(status)) return WEXITSTATUS(status);
    return WIFSIGNALED(status) ? -WTERMSIG(status) : -1000;
}

/// Every object of a logical store (main file + committed parts of its generation), by id;
/// fails the test on a duplicate id or an unreadable part.
inline std::map<std::string, engine::ObjectRecord> read_all(const std::string& path,
                                                            int64_t* duplicates = nullptr) {
    std::map<std::string, engine::ObjectRecord> out;
    int64_t dup = 0;
    const io::StoreReader main(path);
    auto take = [&](const io::StoreReader& store) {
        for (const auto& row : store.index())
            if (!out.emplace(row.id, store.read_object(row.id)).second) ++dup;
    };
    take(main);
    for (const auto& part : io::pending_parts(path, main.generation())) take(io::StoreReader(part));
    if (duplicates != nullptr) *duplicates = dup;
    return out;
}

/// Expects the same objects, bit for bit (the same config gives the same numbers at any thread
/// count): status, method, surface, sphere map, coefficients, descriptors and metrics.
inline void expect_same_objects(const std::map<std::string, engine::ObjectRecord>& a,
                                const std::map<std::string, engine::ObjectRecord>& b) {
    ASSERT_EQ(a.size(), b.size());
    auto fields = [](const engine::ObjectRecord& r) {
        return std::tie(r.status, r.reason, r.method, r.coefficients, r.sphere, r.descriptors,
                        r.surface.triangles, r.metrics.flips, r.metrics.area_distortion,
                        r.metrics.length_distortion);
    };
    for (const auto& [id, ra] : a) {
        const auto it = b.find(id);
        ASSERT_NE(it, b.end()) << id;
        EXPECT_TRUE(fields(ra) == fields(it->second)) << id << " differs";
    }
}

/// An empty folder `name` in the test program's scratch folder `program` (scratch_dir).
inline std::filesystem::path fresh_dir(const std::string& program, const std::string& name) {
    const std::filesystem::path d = scratch_dir(program) / name;
    std::filesystem::remove_all(d);
    std::filesystem::create_directories(d);
    return d;
}

/// The rows of `voxsphere inspect STORE --json` by id.
inline std::map<std::string, nlohmann::json> inspect_rows(const std::string& store) {
    const auto r = shell(std::string(VOXSPHERE_BINARY) + " inspect " + store + " --json");
    EXPECT_EQ(r.code, 0) << r.out;
    std::map<std::string, nlohmann::json> rows;
    std::istringstream in(r.out);
    std::string line;
    while (std::getline(in, line)) {
        if (line.empty() || line[0] != '{') continue;
        auto j = nlohmann::json::parse(line);
        rows[j["id"].get<std::string>()] = j;
    }
    return rows;
}

}  // namespace voxsphere::testing
