// Bounded memory (issue #8): the peak RSS of a 2,000-object run is within 20 % of that of a
// 200-object run (label `slow`, ~2 min). Ten label maps of 200 small boxes each: the 200-object
// run reads one of them, the 2,000-object run all ten.
#include <gtest/gtest.h>

#include <filesystem>

#include "tests/apps/store_resume_helpers.h"
#include "tests/helpers.h"

namespace fs = std::filesystem;
using namespace voxsphere;
namespace vt = voxsphere::testing;

TEST(ScaleSlowTest, peak_rss_does_not_grow_with_the_number_of_objects) {
    const fs::path dir = vt::scratch_dir("scale");
    std::vector<std::string> files;
    for (int i = 0; i < 10; ++i) {
        files.push_back((dir / ("boxes" + std::to_string(i) + ".nii.gz")).string());
        io::write_label_image(vt::box_grid(200, 100 + static_cast<uint64_t>(i)), files.back());
    }
    auto run = [&](int n_files, const std::string& store, long& rss_kib) {
        std::vector<std::string> args{"run"};
        for (int i = 0; i < n_files; ++i) args.push_back(files[static_cast<size_t>(i)]);
        for (const auto& a : {"--out", store.c_str(), "--threads", "2", "--quiet"}) args.push_back(a);
        for (auto& a : vt::quick_config()) args.push_back(a);
        return vt::wait_child(vt::spawn(args, (dir / "log").string()), &rss_kib);
    };
    long small = 0, large = 0;
    const int a = run(1, (dir / "s200.h5").string(), small);
    const int b = run(10, (dir / "s2000.h5").string(), large);
    ASSERT_TRUE(a == 0 || a == 3) << a;
    ASSERT_TRUE(b == 0 || b == 3) << b;
    EXPECT_EQ(io::StoreReader((dir / "s2000.h5").string()).index().size(), 2000u);
    std::printf("peak RSS: 200 objects %ld KiB, 2000 objects %ld KiB (ratio %.3f)\n", small,
                large, static_cast<double>(large) / static_cast<double>(small));
    EXPECT_LE(static_cast<double>(large), 1.2 * static_cast<double>(small));
}
