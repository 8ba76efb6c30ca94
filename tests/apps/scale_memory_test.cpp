// Memory of a run (DESIGN §3's bounded memory): an object in flight holds its cropped box and
// its own arrays, never the image. Two large, mostly empty label images, each with one small
// ball, run in one process on one thread: the source reads the second file while the first
// file's object is still in flight, so a task that held its image would keep the labels of two
// images resident at once.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "io/store.h"
#include "tests/apps/store_resume_helpers.h"
#include "tests/helpers.h"

namespace fs = std::filesystem;
using namespace voxsphere;
namespace vt = voxsphere::testing;

namespace {

/// Writes an uncompressed NIfTI-1 file of uint8 voxels: an n³ image of zeros with a ball of
/// label 1, radius 6 voxels, centred at voxel (12, 12, 12); slice by slice, so that this process
/// never holds the image: Linux counts the peak RSS of this process in the ru_maxrss of the
/// children it starts (vfork + exec), which would hide theirs.
void write_ball(const std::string& path, int16_t n) {
    std::array<char, 352> header{};  // the 348-byte header and 4 bytes of extension flags
    auto put = [&](size_t at, auto value) {
        std::memcpy(header.data() + at, &value, sizeof value);
    };
    put(0, int32_t{348});
    for (size_t k = 0; k < 8; ++k)  // dim: 3 axes of n voxels
        put(40 + 2 * k, static_cast<int16_t>(k == 0 ? 3 : k <= 3 ? n : 1));
    put(70, int16_t{2});  // datatype: unsigned char
    put(72, int16_t{8});  // bits per voxel
    for (size_t k = 0; k < 4; ++k) put(76 + 4 * k, 1.0f);  // qfac and the spacing
    put(108, 352.0f);     // vox_offset
    std::memcpy(header.data() + 344, "n+1", 4);
    std::ofstream out(path, std::ios::binary);
    out.write(header.data(), static_cast<std::streamsize>(header.size()));
    std::vector<char> slice(static_cast<size_t>(n) * static_cast<size_t>(n));
    for (int64_t z = 0; z < n; ++z) {
        std::fill(slice.begin(), slice.end(), 0);
        for (int64_t y = 0; y < n; ++y)
            for (int64_t x = 0; x < n; ++x) {
                const int64_t dx = x - 12, dy = y - 12, dz = z - 12;
                if (dx * dx + dy * dy + dz * dz <= 36) slice[static_cast<size_t>(x + n * y)] = 1;
            }
        out.write(slice.data(), static_cast<std::streamsize>(slice.size()));
    }
    ASSERT_TRUE(out.good()) << path;
}

}  // namespace

TEST(ScaleMemoryTest, objects_in_flight_hold_their_box_not_the_image) {
    const fs::path dir = vt::scratch_dir("scale_memory");
    constexpr int16_t kLarge = 320;  // 32.8 M voxels: 125 MiB of int32 labels
    const double image_kib = 4.0 * kLarge * kLarge * kLarge / 1024.0;
    const std::string small = (dir / "small.nii").string();
    write_ball(small, 40);
    std::vector<std::string> large;
    for (const char* name : {"large_a.nii", "large_b.nii"}) {
        large.push_back((dir / name).string());
        write_ball(large.back(), kLarge);
    }
    auto run = [&](const std::vector<std::string>& inputs, const std::string& store,
                   long& rss_kib) {
        std::vector<std::string> args{"run"};
        args.insert(args.end(), inputs.begin(), inputs.end());
        for (const char* a : {"--out", store.c_str(), "--overwrite", "--threads", "1", "--quiet",
                              "--set", "param.method=harmonic", "--set", "optimize.enabled=false"})
            args.emplace_back(a);
        for (auto& a : vt::quick_config()) args.push_back(a);
        return vt::wait_child(vt::spawn(args, (dir / "log").string()), &rss_kib);
    };
    long base_kib = 0, large_kib = 0;
    ASSERT_EQ(run({small}, (dir / "small.h5").string(), base_kib), 0);
    ASSERT_EQ(run(large, (dir / "large.h5").string(), large_kib), 0);
    std::printf("peak RSS: one %lld³ image %ld KiB, two %lld³ images %ld KiB (labels of one: "
                "%.0f KiB)\n",
                40LL, base_kib, static_cast<long long>(kLarge), large_kib, image_kib);
    // One image's labels resident at a time (read once per file, then cropped and freed), not
    // two: with the second file's labels read while the first's are still held, the growth is
    // over 2× one image's labels.
    EXPECT_LT(static_cast<double>(large_kib - base_kib), 1.5 * image_kib);

    // The objects of the large images are the one of the small image, bit for bit: only its box
    // is used.
    const io::StoreReader s((dir / "small.h5").string()), l((dir / "large.h5").string());
    const auto reference = s.read_object("small", true);
    for (const char* id : {"large_a", "large_b"}) {
        const auto r = l.read_object(id, true);
        EXPECT_EQ(r.surface.vertices, reference.surface.vertices) << id;
        EXPECT_EQ(r.sphere, reference.sphere) << id;
        EXPECT_EQ(r.coefficients, reference.coefficients) << id;
    }
}
