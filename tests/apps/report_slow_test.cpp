// `voxsphere demo` writes the report of its run: every picture decodes to its size and is not
// blank, the page references only files that exist, and headless Chromium loads it without
// console messages and draws a screenshot that is not blank.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "tests/apps/report_check.h"
#include "tests/helpers.h"

namespace fs = std::filesystem;

TEST(ReportSlowTest, demo_report_loads_in_chromium) {
    const fs::path dir = voxsphere::testing::scratch_dir("report_slow_test") / "demo";
    const auto r = report_check::shell(std::string(VOXSPHERE_BINARY) + " demo --quiet --out " +
                                       dir.string());
    ASSERT_TRUE(r.code == 0 || r.code == 3) << r.out;
    const fs::path out = dir / "report";
    EXPECT_NE(r.out.find("report: " + (out / "index.html").string()), std::string::npos) << r.out;
    report_check::check_folder(out);

    std::ifstream mf(out / "report.json");
    const auto manifest = nlohmann::json::parse(mf);
    ASSERT_EQ(manifest["objects"].size(), 5u);
    for (const auto& o : manifest["objects"]) {
        const std::string id = o["row"]["id"];
        SCOPED_TRACE(id);
        if (o["row"]["status"] != "done") continue;
        EXPECT_TRUE(fs::is_regular_file(out / "img" / (id + ".final.surface_sphere.png")));
        EXPECT_TRUE(fs::is_regular_file(out / "img" / (id + ".areas.png")));
        EXPECT_TRUE(fs::is_regular_file(out / "img" / (id + ".reconstructions.png")));
        EXPECT_EQ(o["reconstructions"].size(), 3u);
    }

    const std::string browser = report_check::chromium();
    if (browser.empty()) GTEST_SKIP() << "chromium is not installed (scripts/setup.sh installs it)";
    const fs::path scratch = voxsphere::testing::scratch_dir("report_slow_test");
    report_check::check_in_chromium(browser, out, scratch);

    // The optional 3D view: three.js copied into the folder (scripts/setup.sh installs it with
    // npm), one button per object, and its drawing.
    if (!fs::is_regular_file(out / "three.min.js"))
        GTEST_SKIP() << "no three.js (scripts/setup.sh installs it): no 3D view to test";
    const std::string html = report_check::read_text(out / "index.html");
    size_t buttons = 0;
    for (size_t at = html.find("<div class=\"v3d\""); at != std::string::npos;
         at = html.find("<div class=\"v3d\"", at + 1))
        ++buttons;
    EXPECT_EQ(buttons, 5u);
    if (!report_check::check_3d_view(browser, out, scratch))
        GTEST_SKIP() << "this Chromium has no WebGL (SwiftShader): the 3D view is not drawn";
}
