// `voxsphere report`: a small run (the bar phantom and an unreadable file) gives a page with
// the table, every picture of the done object, valid PNGs of the sizes the page gives, only
// local references; bad requests fail with a message.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "engine/phantoms.h"
#include "io/image_io.h"
#include "tests/apps/report_check.h"
#include "tests/helpers.h"

namespace fs = std::filesystem;
using report_check::shell;

namespace {

std::string command(const std::string& args) { return std::string(VOXSPHERE_BINARY) + " " + args; }

/// The bar phantom and a broken file run into one store (once per test program).
const fs::path& small_store() {
    static const fs::path store = [] {
        const fs::path dir = voxsphere::testing::scratch_dir("report_test");
        const auto bar = (dir / "bar.nii.gz").string();
        voxsphere::io::write_label_image(voxsphere::engine::demo_phantom("bar").image, bar);
        { std::ofstream(dir / "broken.nii.gz") << "this is not an image"; }
        const fs::path s = dir / "small.h5";
        const auto r = shell(command("run --quiet " + bar + " " + (dir / "broken.nii.gz").string() +
                                       " --out " + s.string()));
        EXPECT_EQ(r.code, 3) << r.out;  // one failure record
        return s;
    }();
    return store;
}

}  // namespace

TEST(ReportTest, small_run_gives_a_complete_page) {
    const fs::path out = voxsphere::testing::scratch_dir("report_test") / "report";
    const auto r = shell(command("report " + small_store().string() + " --out " + out.string()));
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("report: " + (out / "index.html").string()), std::string::npos) << r.out;
    report_check::check_folder(out);

    // The bar was optimized (the default), so it has two maps: the harmonic one and the stored.
    for (const char* pic : {"bar.harmonic.surface_sphere.png", "bar.final.surface_sphere.png",
                            "bar.harmonic.phi_theta.png", "bar.final.phi_theta.png",
                            "bar.areas.png", "bar.reconstructions.png", "bar.tradeoff.png",
                            "tradeoff.png"})
        EXPECT_TRUE(fs::is_regular_file(out / "img" / pic)) << pic;
    const std::string html = report_check::read_text(out / "index.html");
    const auto images = report_check::page_images(html);
    EXPECT_EQ(images.size(), 8u);  // the trade-off of the store and of the bar among them

    // Reconstructions at three degrees (5, 10, 20 for a degree-20 fit, fewer when fitted lower).
    std::ifstream mf(out / "report.json");
    const auto manifest = nlohmann::json::parse(mf);
    ASSERT_EQ(manifest["objects"].size(), 2u);
    for (const auto& o : manifest["objects"]) {
        const auto& row = o["row"];
        if (row["id"] == "broken") {
            EXPECT_EQ(row["status"], "failed");
            EXPECT_TRUE(o["reconstructions"].empty());
            // The failure is in the table with its reason.
            EXPECT_NE(html.find("<tr class=\"failed\">"), std::string::npos);
            EXPECT_NE(html.find("broken.nii.gz"), std::string::npos);
            continue;
        }
        const int fitted = row["sh_degree"].get<int>();
        std::vector<int> degrees;
        for (const auto& rec : o["reconstructions"]) {
            degrees.push_back(rec["degree"].get<int>());
            EXPECT_TRUE(fs::is_regular_file(out / rec["file"].get<std::string>()));
        }
        if (fitted >= 20)
            EXPECT_EQ(degrees, (std::vector<int>{5, 10, 20}));
        else
            EXPECT_EQ(degrees.back(), fitted);
        EXPECT_TRUE(o.contains("harmonic_map")) << o.dump();
        // The harmonic map's point of the trade-off: its D_A, stretch and fit errors.
        const auto& h = o["harmonic_figures"];
        const std::string top = std::to_string(fitted);
        const std::vector<std::string> keys = {"area_distortion", "stretch_l2",
                                               "reconstruction_rms_voxels_L" + top,
                                               "heldback_rms_voxels_L" + top};
        for (const auto& key : keys)
            EXPECT_TRUE(h.contains(key) && h[key].is_number()) << key << ": " << h.dump();
    }

    // --ids: only that object; a report into the same folder leaves no old pictures behind.
    const auto r2 = shell(command("report " + small_store().string() + " --ids broken --out " +
                                    out.string()));
    ASSERT_EQ(r2.code, 0) << r2.out;
    EXPECT_FALSE(fs::exists(out / "img" / "bar.areas.png"));
    EXPECT_TRUE(report_check::page_images(report_check::read_text(out / "index.html")).empty());
}

TEST(ReportTest, bad_requests_fail_with_a_message) {
    const fs::path out = voxsphere::testing::scratch_dir("report_test") / "bad";
    auto r = shell(command("report " + small_store().string() + " --ids bar,nosuch --out " +
                             out.string()));
    EXPECT_EQ(r.code, 1);
    EXPECT_NE(r.out.find("no object 'nosuch'"), std::string::npos) << r.out;

    r = shell(command("report " + (out / "missing.h5").string() + " --out " + out.string()));
    EXPECT_EQ(r.code, 1);
    EXPECT_NE(r.out.find("missing.h5"), std::string::npos) << r.out;

    // Without a usable Python the message says what to install.
    r = shell("VOXSPHERE_PYTHON=/nonexistent/python3 " +
              command("report " + small_store().string() + " --ids bar --out " + out.string()));
    EXPECT_EQ(r.code, 1);
    EXPECT_NE(r.out.find("python3-matplotlib"), std::string::npos) << r.out;

    // A Python without matplotlib: the script's own exit code 4 gives the same advice.
    const fs::path fake = out / "python-without-matplotlib";
    {
        std::ofstream f(fake);
        f << "#!/bin/sh\nexec /usr/bin/python3 -c 'import sys; sys.modules[\"matplotlib\"] = "
             "None; sys.argv = sys.argv[1:]; exec(open(sys.argv[0]).read())' \"$@\"\n";
    }
    fs::permissions(fake, fs::perms::owner_all);
    r = shell("VOXSPHERE_PYTHON=" + fake.string() + " " +
              command("report " + small_store().string() + " --ids bar --out " + out.string()));
    EXPECT_EQ(r.code, 1);
    EXPECT_NE(r.out.find("is missing a Python module"), std::string::npos) << r.out;
}
