// `voxsphere demo` writes the report of its run: every picture decodes to its size and is not
// blank, the page references only files that exist, and headless Chromium loads it without
// console messages and draws a screenshot that is not blank.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <regex>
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

    // Sorting: two clicks on "vertices" sort the rows by vertex count, largest first.
    std::map<std::string, int64_t> vertices;
    for (const auto& o : manifest["objects"])
        vertices[o["row"]["id"]] = o["row"]["vertices"].get<int64_t>();
    const std::string sorted = report_check::dom_after(
        browser, out, scratch,
        "var th = Array.prototype.find.call(document.querySelectorAll('th'),"
        " function (h) { return h.textContent === 'vertices'; }); th.click(); th.click();");
    const std::string table = sorted.substr(0, sorted.find("</table>"));
    std::vector<int64_t> order;
    const std::regex link(R"re(<a href="#([^"]+)">)re");
    for (auto it = std::sregex_iterator(table.begin(), table.end(), link);
         it != std::sregex_iterator(); ++it)
        order.push_back(vertices.at((*it)[1]));
    EXPECT_EQ(order.size(), vertices.size());
    EXPECT_TRUE(std::is_sorted(order.rbegin(), order.rend())) << "rows not by vertices, desc.";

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
    const std::string drawn = report_check::dom_after(
        browser, out, scratch, "document.querySelector('div.v3d button').click();");
    // (the message as the box's text, not in the script's source)
    if (drawn.find("\">This browser has no WebGL") != std::string::npos)
        GTEST_SKIP() << "this Chromium has no WebGL (SwiftShader): the 3D view is not drawn";
    EXPECT_NE(drawn.find("<canvas"), std::string::npos) << "no 3D view drawn";
}
