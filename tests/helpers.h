#pragma once
/// Procedural voxel fixtures for the tests (STYLE: tests/helpers.h).
#include <array>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <initializer_list>
#include <string>
#include <system_error>
#include <sys/wait.h>
#include <unistd.h>

#include "engine/config.h"
#include "engine/image.h"
#include "engine/phantoms.h"
#include "stages/pipeline.h"

namespace voxsphere::testing {

/// Exit code and output (stdout and stderr together) of a shell command.
struct ShellResult {
    int code = -1;
    std::string out;
};
inline ShellResult shell(const std::string& command) {
    ShellResult r;
    FILE* p = popen((command + " 2>&1").c_str(), "r");
    if (p == nullptr) return r;
    std::array<char, 4096> buf{};
    size_t n;
    while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
    const int status = pclose(p);
    r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    return r;
}

/// A mask of `size` voxels (with the caller's margin) holding the listed voxels.
inline engine::VoxelMask mask_of(std::array<int64_t, 3> size,
                                 std::initializer_list<std::array<int64_t, 3>> voxels) {
    engine::VoxelMask m;
    m.frame.size = size;
    m.data.assign(static_cast<size_t>(m.frame.voxel_count()), 0);
    for (const auto& v : voxels) m.data[m.frame.linear(v[0], v[1], v[2])] = 1;
    return m;
}

/// A mask from a predicate over voxel indices.
template <class Inside>
engine::VoxelMask mask_from(std::array<int64_t, 3> size, Inside inside) {
    engine::VoxelMask m;
    m.frame.size = size;
    m.data.assign(static_cast<size_t>(m.frame.voxel_count()), 0);
    for (int64_t z = 0; z < size[2]; ++z)
        for (int64_t y = 0; y < size[1]; ++y)
            for (int64_t x = 0; x < size[0]; ++x)
                if (inside(x, y, z)) m.data[m.frame.linear(x, y, z)] = 1;
    return m;
}

/// This process's scratch folder for one test program (`<tmp>/voxsphere_<name>_<pid>`),
/// created on first use and removed when the program exits.
inline std::filesystem::path scratch_dir(const std::string& name) {
    struct Owned {
        std::filesystem::path path;
        ~Owned() {
            std::error_code ec;
            std::filesystem::remove_all(path, ec);
        }
    };
    static const Owned dir{[&] {
        auto d = std::filesystem::temp_directory_path() /
                 ("voxsphere_" + name + "_" + std::to_string(::getpid()));
        std::filesystem::create_directories(d);
        return d;
    }()};
    return dir.path;
}

/// Path into ../shared/data, or empty when the folder is absent (tests then GTEST_SKIP()).
inline std::string shared_data(const std::string& relative) {
    const std::filesystem::path p = std::filesystem::path(VOXSPHERE_SHARED_DATA) / relative;
    return std::filesystem::exists(p) ? p.string() : std::string();
}

/// A demo phantom through the pipeline with `param.method = method`, the optimizer on or off,
/// and a degree-1 fit (the tests here look at the sphere map, not the expansion).
inline engine::ObjectRecord map_record(const std::string& id, const std::string& method,
                                       bool optimize, engine::Config config = {}) {
    config.param.method = method;
    config.optimize.enabled = optimize;
    config.sh.degree = 1;
    config.sh.error_degrees = {1};
    engine::ObjectRecord r;
    stages::run_pipeline(engine::demo_phantom(id).image, 0, config, r);
    return r;
}

}  // namespace voxsphere::testing
