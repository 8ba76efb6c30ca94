// Hostile and broken input through the voxsphere executable (issue #11): every file is generated
// here, in this process's scratch folder. Run-level errors exit 1 with one line naming the file
// and the reason; object-level errors become failure records (failed_stage + reason) while the
// other objects of the run complete (exit 3).
#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "engine/image.h"
#include "io/image_io.h"
#include "tests/helpers.h"

namespace fs = std::filesystem;
using voxsphere::engine::LabelImage;

namespace {

using Result = voxsphere::testing::ShellResult;

Result run(const std::string& args) {
    return voxsphere::testing::shell(std::string(VOXSPHERE_BINARY) + " " + args);
}

fs::path dir(const std::string& name) {
    const fs::path d = voxsphere::testing::scratch_dir("bad_input_test") / name;
    fs::create_directories(d);
    return d;
}

std::map<std::string, nlohmann::json> inspect(const std::string& store) {
    const auto r = run("inspect " + store + " --json");
    EXPECT_EQ(r.code, 0) << r.out;
    std::map<std::string, nlohmann::json> rows;
    std::istringstream in(r.out);
    for (std::string line; std::getline(in, line);)
        if (!line.empty()) {
            auto j = nlohmann::json::parse(line);
            rows[j["id"].get<std::string>()] = j;
        }
    return rows;
}

// Non-empty lines of a command's output.
std::vector<std::string> lines_of(const std::string& out) {
    std::vector<std::string> v;
    std::istringstream in(out);
    for (std::string line; std::getline(in, line);)
        if (!line.empty()) v.push_back(line);
    return v;
}

bool contains(const std::string& s, const std::string& part) {
    return s.find(part) != std::string::npos;
}

// A ball of radius r in an n³ image, spacing 1.
LabelImage ball(int64_t n, double r) {
    const double c = 0.5 * static_cast<double>(n - 1);
    return voxsphere::engine::make_binary_image({n, n, n}, [&](int64_t x, int64_t y, int64_t z) {
        const double dx = static_cast<double>(x) - c, dy = static_cast<double>(y) - c,
                     dz = static_cast<double>(z) - c;
        return dx * dx + dy * dy + dz * dz <= r * r;
    });
}

template <class Inside>
LabelImage image_of(std::array<int64_t, 3> size, Inside inside) {
    return voxsphere::engine::make_binary_image(size, inside);
}

std::string read_bytes(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void write_bytes(const fs::path& p, const std::string& bytes) {
    std::ofstream(p, std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// An uncompressed NIfTI-1 file of a small ball, with the header patched by `patch`
// (dim: int16[8] at 40, pixdim: float[8] at 76; see the NIfTI-1 header layout).
template <class Patch>
fs::path patched_nifti(const fs::path& d, const std::string& name, Patch patch) {
    const fs::path p = d / (name + ".nii");
    voxsphere::io::write_label_image(ball(8, 2.5), p.string());
    std::string b = read_bytes(p);
    patch(b);
    write_bytes(p, b);
    return p;
}

void set_i16(std::string& b, size_t at, int16_t v) { std::memcpy(b.data() + at, &v, 2); }
void set_f32(std::string& b, size_t at, float v) { std::memcpy(b.data() + at, &v, 4); }

// A NRRD file: the given header fields, then `data` raw (little endian).
fs::path nrrd(const fs::path& d, const std::string& name, const std::string& fields,
              const std::string& data) {
    const fs::path p = d / (name + ".nrrd");
    write_bytes(p, "NRRD0004\n" + fields + "encoding: raw\nendian: little\n\n" + data);
    return p;
}

std::string zeros(size_t n) { return std::string(n, '\0'); }

// A MetaImage file with its data after the header (LOCAL).
fs::path mha(const fs::path& d, const std::string& name, const std::string& fields,
             const std::string& data) {
    const fs::path p = d / (name + ".mha");
    write_bytes(p, "ObjectType = Image\n" + fields + "ElementDataFile = LOCAL\n" + data);
    return p;
}

// A FreeSurfer MGH header (big endian, 284 bytes) claiming `dims`, followed by `data`.
fs::path mgh(const fs::path& d, const std::string& name, std::array<int32_t, 3> dims,
             const std::string& data) {
    std::string h(284, '\0');
    auto be32 = [&](size_t at, uint32_t v) {
        for (int k = 0; k < 4; ++k) h[at + static_cast<size_t>(k)] = static_cast<char>(v >> (24 - 8 * k));
    };
    be32(0, 1);                                   // version
    for (size_t k = 0; k < 3; ++k) be32(4 + 4 * k, static_cast<uint32_t>(dims[k]));
    be32(16, 1);                                  // frames
    be32(20, 0);                                  // MRI_UCHAR
    h[28] = 0;                                    // goodRASflag (short) = 0: default geometry
    h[29] = 0;
    const fs::path p = d / (name + ".mgh");
    write_bytes(p, h + data);
    return p;
}

// Exit code, output and peak RSS (KiB) of the executable run directly with `args`.
struct Measured {
    int code = -1;
    std::string out;
    long max_rss_kib = 0;
};
Measured run_measured(const std::vector<std::string>& args) {
    int pipefd[2];
    if (pipe(pipefd) != 0) return {};
    const pid_t pid = fork();
    if (pid == 0) {
        dup2(pipefd[1], 1);
        dup2(pipefd[1], 2);
        close(pipefd[0]);
        std::vector<char*> argv;
        std::string bin = VOXSPHERE_BINARY;
        argv.push_back(bin.data());
        std::vector<std::string> copy = args;
        for (auto& a : copy) argv.push_back(a.data());
        argv.push_back(nullptr);
        execv(bin.c_str(), argv.data());
        _exit(127);
    }
    close(pipefd[1]);
    Measured m;
    char buf[4096];
    ssize_t n;
    while ((n = read(pipefd[0], buf, sizeof buf)) > 0) m.out.append(buf, static_cast<size_t>(n));
    close(pipefd[0]);
    int status = 0;
    rusage usage{};
    wait4(pid, &status, 0, &usage);
    m.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    m.max_rss_kib = usage.ru_maxrss;
    return m;
}

}  // namespace

// Each broken file gives a failure record whose reason names the file and says what is wrong,
// and the good object of the same run is done (exit 3).
TEST(BadInputTest, broken_files_become_failure_records_and_the_rest_completes) {
    const auto d = dir("files");
    std::vector<std::pair<fs::path, std::vector<std::string>>> cases;  // file, reason parts
    const fs::path good = d / "good.nii.gz";
    voxsphere::io::write_label_image(ball(12, 4.0), good.string());

    {  // truncated .nii.gz: the gzip stream is cut in the middle
        const fs::path p = d / "trunc_gz.nii.gz";
        voxsphere::io::write_label_image(ball(24, 9.0), p.string());
        const std::string b = read_bytes(p);
        write_bytes(p, b.substr(0, b.size() / 2));
        cases.push_back({p, {"truncated"}});
    }
    // truncated .nrrd: 8x8x8 uint8 announced, 100 bytes present
    cases.push_back({nrrd(d, "trunc_nrrd", "type: uint8\ndimension: 3\nsizes: 8 8 8\n", zeros(100)),
                     {"truncated NRRD data (100 of 512 bytes)"}});
    {  // truncated gzip-encoded .nrrd (as written by ITK): teem's message chain in one line
        const fs::path p = d / "trunc_nrrd_gz.nrrd";
        voxsphere::io::write_label_image(ball(24, 9.0), p.string());
        const std::string b = read_bytes(p);
        ASSERT_NE(b.find("encoding: gzip"), std::string::npos);
        write_bytes(p, b.substr(0, b.size() - 200));
        cases.push_back({p, {"Error reading"}});
    }
    // NIfTI whose dims claim more voxels than the file holds
    cases.push_back({patched_nifti(d, "dims_lie", [](std::string& b) { set_i16(b, 44, 80); }),
                     {"truncated NIfTI file"}});
    // MetaImage with more voxels announced than present
    cases.push_back({mha(d, "mha_short", "NDims = 3\nDimSize = 10 10 10\nElementType = MET_UCHAR\n",
                         zeros(999)),
                     {"truncated MetaImage data"}});
    // dimensions beyond input.max_voxels (default 1e9): refused before allocating
    cases.push_back({patched_nifti(d, "huge_nifti",
                                   [](std::string& b) {
                                       for (size_t k = 1; k <= 3; ++k) set_i16(b, 40 + 2 * k, 32767);
                                   }),
                     {"exceeds the limit"}});
    cases.push_back({nrrd(d, "huge_nrrd", "type: uint8\ndimension: 3\nsizes: 100000 100000 100000\n",
                          zeros(64)),
                     {"exceeds the limit"}});
    // a product that overflows 64 bits
    cases.push_back({nrrd(d, "overflow_nrrd",
                          "type: uint8\ndimension: 3\nsizes: 4000000000 4000000000 4000000000\n",
                          zeros(64)),
                     {"too large"}});
    cases.push_back({mgh(d, "huge_mgh", {100000, 100000, 100000}, zeros(64)), {"exceeds the limit"}});
    // zero, negative, NaN spacing
    cases.push_back({patched_nifti(d, "zero_spacing", [](std::string& b) { set_f32(b, 80, 0.0f); }),
                     {"spacing"}});
    cases.push_back({patched_nifti(d, "nan_spacing",
                                   [](std::string& b) {
                                       set_f32(b, 84, std::numeric_limits<float>::quiet_NaN());
                                   }),
                     {"spacing"}});
    cases.push_back({nrrd(d, "negative_spacing",
                          "type: uint8\ndimension: 3\nsizes: 2 2 2\nspacings: 1 -1 1\n", zeros(8)),
                     {"spacing"}});
    cases.push_back({mha(d, "zero_spacing_mha",
                         "NDims = 3\nDimSize = 2 2 2\nElementSpacing = 1 0 1\nElementType = MET_UCHAR\n",
                         zeros(8)),
                     {"spacing"}});
    // 2D and 4D images
    cases.push_back({nrrd(d, "flat2d", "type: uint8\ndimension: 2\nsizes: 4 4\n", zeros(16)),
                     {"2D image"}});
    cases.push_back({patched_nifti(d, "series4d",
                                   [](std::string& b) {
                                       set_i16(b, 40, 4);
                                       set_i16(b, 48, 3);
                                   }),
                     {"4D image", "time points"}});
    // float masks with NaN and inf
    {
        std::string data(8 * 4, '\0');
        const float nan = std::numeric_limits<float>::quiet_NaN();
        const float one = 1.0f;
        for (size_t i = 0; i < 8; ++i) std::memcpy(data.data() + 4 * i, i == 3 ? &nan : &one, 4);
        cases.push_back({nrrd(d, "float_nan", "type: float\ndimension: 3\nsizes: 2 2 2\n", data),
                         {"non-integer value nan"}});
        const float inf = std::numeric_limits<float>::infinity();
        std::memcpy(data.data() + 12, &inf, 4);
        cases.push_back({nrrd(d, "float_inf", "type: float\ndimension: 3\nsizes: 2 2 2\n", data),
                         {"non-integer value inf"}});
    }
    // an empty mask
    {
        const fs::path p = d / "empty.nii.gz";
        LabelImage e;
        e.frame.size = {6, 6, 6};
        e.labels.assign(216, 0);
        voxsphere::io::write_label_image(e, p.string());
        cases.push_back({p, {"empty mask"}});
    }

    std::string args = "run --quiet --out " + (d / "s.h5").string() + " " + good.string();
    for (const auto& [p, parts] : cases) args += " " + p.string();
    const auto r = run(args);
    EXPECT_EQ(r.code, 3) << r.out;
    const auto rows = inspect((d / "s.h5").string());
    ASSERT_EQ(rows.size(), cases.size() + 1) << r.out;
    EXPECT_EQ(rows.at("good")["status"], "done") << rows.at("good").dump();
    for (const auto& [p, parts] : cases) {
        const std::string id = voxsphere::io::file_stem(p.string());
        SCOPED_TRACE(id);
        ASSERT_TRUE(rows.count(id)) << id;
        const auto& j = rows.at(id);
        const std::string reason = j["reason"].get<std::string>();
        EXPECT_EQ(j["status"], "failed") << j.dump();
        EXPECT_EQ(j["failed_stage"], "load") << j.dump();
        EXPECT_TRUE(contains(reason, p.string())) << reason;
        for (const auto& part : parts) EXPECT_TRUE(contains(reason, part)) << reason;
        EXPECT_EQ(reason.find('\n'), std::string::npos) << reason;
        EXPECT_NE(reason.back(), ':') << "a reason must say why: " << reason;
        std::printf("%s\n", reason.c_str());
    }
}

// A header claiming 100000³ voxels is refused from the header: the process stays small.
TEST(BadInputTest, huge_dimensions_are_refused_before_allocating) {
    const auto d = dir("huge");
    for (const auto& p :
         {nrrd(d, "huge", "type: uint16\ndimension: 3\nsizes: 100000 100000 100000\n", zeros(64)),
          mgh(d, "huge", {100000, 100000, 100000}, zeros(64)),
          mha(d, "huge", "NDims = 3\nDimSize = 100000 100000 100000\nElementType = MET_UCHAR\n",
              zeros(64))}) {
        SCOPED_TRACE(p.string());
        const auto m = run_measured({"run", p.string(), "--out",
                                     (d / (p.extension().string().substr(1) + ".h5")).string()});
        EXPECT_EQ(m.code, 1) << m.out;  // the only object failed
        EXPECT_TRUE(contains(m.out, "exceeds the limit")) << m.out;
        EXPECT_LT(m.max_rss_kib, 400 * 1024) << "peak RSS " << m.max_rss_kib << " KiB";
    }
    // The configured limit applies: a 20³ image with input.max_voxels=1000.
    const fs::path small = d / "small.nii.gz";
    voxsphere::io::write_label_image(ball(20, 6.0), small.string());
    const auto r = run("run " + small.string() + " --out " + (d / "limit.h5").string() +
                       " --set input.max_voxels=1000");
    EXPECT_EQ(r.code, 1) << r.out;
    EXPECT_TRUE(contains(r.out, "exceeds the limit of 1000 voxels")) << r.out;
}

// Objects that are valid input but hard: a mask touching the border (its surface still closes),
// one voxel, a handle and a cavity; with repair off the handle is a topology failure.
TEST(BadInputTest, border_single_voxel_handle_and_cavity_objects) {
    const auto d = dir("objects");
    const fs::path border = d / "border.nii.gz";
    // A box filling the whole image: every face touches the border.
    voxsphere::io::write_label_image(image_of({6, 7, 8}, [](int64_t, int64_t, int64_t) { return 1; }),
                                     border.string());
    const fs::path voxel = d / "voxel.nii.gz";
    voxsphere::io::write_label_image(
        image_of({5, 5, 5}, [](int64_t x, int64_t y, int64_t z) { return x == 2 && y == 2 && z == 2; }),
        voxel.string());
    // A solid torus (square ring) 10x10x3 with a 4x4 hole.
    const fs::path torus = d / "torus.nii.gz";
    voxsphere::io::write_label_image(
        image_of({14, 14, 7},
                 [](int64_t x, int64_t y, int64_t z) {
                     const bool ring = x >= 2 && x < 12 && y >= 2 && y < 12 && z >= 2 && z < 5;
                     const bool hole = x >= 5 && x < 9 && y >= 5 && y < 9;
                     return ring && !hole;
                 }),
        torus.string());
    // A hollow cube: 10³ shell around a 4³ cavity.
    const fs::path cavity = d / "cavity.nii.gz";
    voxsphere::io::write_label_image(
        image_of({14, 14, 14},
                 [](int64_t x, int64_t y, int64_t z) {
                     auto in = [](int64_t v, int64_t lo, int64_t hi) { return v >= lo && v < hi; };
                     return in(x, 2, 12) && in(y, 2, 12) && in(z, 2, 12) &&
                            !(in(x, 5, 9) && in(y, 5, 9) && in(z, 5, 9));
                 }),
        cavity.string());
    const std::string inputs =
        border.string() + " " + voxel.string() + " " + torus.string() + " " + cavity.string();

    // Defaults (repair.mode=minimal, extract.fill_cavities=true): all four are mapped.
    auto r = run("run --quiet " + inputs + " --out " + (d / "default.h5").string());
    EXPECT_EQ(r.code, 0) << r.out;
    auto rows = inspect((d / "default.h5").string());
    ASSERT_EQ(rows.size(), 4u);
    for (const auto& [id, j] : rows) {
        SCOPED_TRACE(id);
        EXPECT_EQ(j["status"], "done") << j.dump();
        EXPECT_EQ(j["flips"], 0);
        EXPECT_NEAR(j["spherical_area_sum"].get<double>(), 4 * M_PI, 1e-6);
    }
    // The full box's surface is its 6x7x8 boundary: V − E + F = 2 with 2(6·7 + 7·8 + 6·8) quads.
    EXPECT_EQ(rows.at("border")["vertices"], 2 * (6 * 7 + 7 * 8 + 6 * 8) + 2);
    // One voxel: a cube, 8 vertices and 12 triangles.
    EXPECT_EQ(rows.at("voxel")["vertices"], 8);
    EXPECT_EQ(rows.at("voxel")["triangles"], 12);
    EXPECT_EQ(rows.at("cavity")["cavities"], 1) << rows.at("cavity").dump();

    // Strict: no repair, no cavity filling: the torus and the hollow cube fail in topology.
    r = run("run --quiet " + inputs + " --out " + (d / "strict.h5").string() +
            " --set repair.mode=off --set extract.fill_cavities=false");
    EXPECT_EQ(r.code, 3) << r.out;
    rows = inspect((d / "strict.h5").string());
    EXPECT_EQ(rows.at("border")["status"], "done");
    EXPECT_EQ(rows.at("voxel")["status"], "done");
    for (const char* id : {"torus", "cavity"}) {
        SCOPED_TRACE(id);
        const auto& j = rows.at(id);
        EXPECT_EQ(j["status"], "failed");
        EXPECT_EQ(j["failed_stage"], "topology") << j.dump();
        EXPECT_FALSE(j["reason"].get<std::string>().empty());
    }
    EXPECT_TRUE(contains(rows.at("torus")["reason"].get<std::string>(), "genus 1"))
        << rows.at("torus")["reason"];
}

// 1,000 labels in one label map, some of one or two voxels: every object is done or failed with
// a reason, and the run stays quick.
TEST(BadInputTest, label_map_with_a_thousand_labels) {
    const auto d = dir("labels");
    // 10x10x10 cells of 4³ voxels: label l fills a 3³ cube in its cell, except every 7th label
    // has a single voxel and every 11th two voxels side by side.
    LabelImage im;
    im.frame.size = {40, 40, 40};
    im.labels.assign(40 * 40 * 40, 0);
    for (int32_t l = 1; l <= 1000; ++l) {
        const int64_t c = l - 1, cx = 4 * (c % 10), cy = 4 * ((c / 10) % 10), cz = 4 * (c / 100);
        for (int64_t z = 0; z < 3; ++z)
            for (int64_t y = 0; y < 3; ++y)
                for (int64_t x = 0; x < 3; ++x) {
                    const bool keep = l % 7 == 0 ? (x == 0 && y == 0 && z == 0)
                                      : l % 11 == 0 ? (y == 0 && z == 0 && x < 2)
                                                    : true;
                    if (keep) im.labels[static_cast<size_t>(im.frame.linear(cx + x, cy + y, cz + z))] = l;
                }
    }
    const fs::path p = d / "many.nii.gz";
    voxsphere::io::write_label_image(im, p.string());
    const auto start = std::chrono::steady_clock::now();
    const auto r = run("run --quiet " + p.string() + " --out " + (d / "s.h5").string() +
                       " --set sh.error_degrees=[2] --set sh.degree=2 --set optimize.enabled=false");
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    EXPECT_TRUE(r.code == 0 || r.code == 3) << r.out;
    const auto rows = inspect((d / "s.h5").string());
    ASSERT_EQ(rows.size(), 1000u);
    int64_t done = 0;
    for (const auto& [id, j] : rows) {
        if (j["status"] == "done") {
            ++done;
            EXPECT_EQ(j["flips"], 0) << id;
        } else {
            EXPECT_EQ(j["status"], "failed") << id;
            EXPECT_FALSE(j["reason"].get<std::string>().empty()) << id;
            EXPECT_FALSE(j["failed_stage"].get<std::string>().empty()) << id;
        }
    }
    EXPECT_EQ(r.code, done == 1000 ? 0 : 3);
    EXPECT_GT(done, 0);
    // 4.6–5.5 s alone on this 2-core machine; the bound only catches a hang or a quadratic
    // blow-up, with room for a loaded machine (26 s measured beside another engineer's tests).
    // Under AddressSanitizer the run is ~10x slower (192 s on the loaded machine): bound x10.
#if defined(__SANITIZE_ADDRESS__)
    constexpr double kBound = 900.0;
#else
    constexpr double kBound = 90.0;
#endif
    EXPECT_LT(seconds, kBound);
    std::printf("1000 labels: %lld done in %.1f s\n", static_cast<long long>(done), seconds);
}

// Run-level errors: exit 1, one line naming the file and the reason.
TEST(BadInputTest, store_problems_are_run_level_errors) {
    const auto d = dir("store");
    const fs::path good = d / "good.nii.gz";
    voxsphere::io::write_label_image(ball(10, 3.5), good.string());
    auto one_line_naming = [](const Result& r, const std::string& path, const std::string& why) {
        EXPECT_EQ(r.code, 1) << r.out;
        const auto lines = lines_of(r.out);
        ASSERT_EQ(lines.size(), 1u) << r.out;
        EXPECT_TRUE(contains(lines[0], path)) << lines[0];
        EXPECT_TRUE(contains(lines[0], why)) << lines[0];
    };
    // Unwritable output folder (a folder without write permission; root ignores permissions,
    // so also a path below a regular file).
    const fs::path locked = d / "locked";
    fs::create_directories(locked);
    fs::permissions(locked, fs::perms::owner_read | fs::perms::owner_exec);
    if (::geteuid() != 0) {
        const std::string out = (locked / "s.h5").string();
        one_line_naming(run("run --quiet " + good.string() + " --out " + out), out, "");
    }
    {
        const fs::path file = d / "plain_file";
        write_bytes(file, "x");
        const std::string out = (file / "s.h5").string();
        one_line_naming(run("run --quiet " + good.string() + " --out " + out), out, "");
    }
    const std::string missing_dir = (d / "no" / "such" / "dir" / "s.h5").string();
    one_line_naming(run("run --quiet " + good.string() + " --out " + missing_dir), missing_dir, "");
    fs::permissions(locked, fs::perms::owner_all);

    // An output file that is not an HDF5 store: inspect and export refuse it; run refuses to
    // replace it without --overwrite.
    const fs::path text = d / "notes.h5";
    write_bytes(text, "these are my notes, not a store\n");
    one_line_naming(run("inspect " + text.string()), text.string(), "not an HDF5 file");
    one_line_naming(run("export " + text.string() + " good --out-dir " + (d / "x").string()),
                    text.string(), "not an HDF5 file");
    one_line_naming(run("run --quiet " + good.string() + " --out " + text.string()), text.string(),
                    "");
    EXPECT_EQ(read_bytes(text), "these are my notes, not a store\n");

    // A store written by a newer format version.
    const fs::path store = d / "s.h5";
    ASSERT_EQ(run("run --quiet " + good.string() + " --out " + store.string()).code, 0);
    const std::string bump = "/usr/bin/python3 -c \"import h5py; f = h5py.File('" + store.string() +
                             "', 'r+'); f.attrs['format_version'] = f.attrs['format_version'] + "
                             "1000; f.close()\"";
    if (std::system(bump.c_str()) != 0) GTEST_SKIP() << "h5py not available for " << bump;
    one_line_naming(run("inspect " + store.string()), store.string(), "newer");
    one_line_naming(run("export " + store.string() + " good --out-dir " + (d / "y").string()),
                    store.string(), "newer");
}
