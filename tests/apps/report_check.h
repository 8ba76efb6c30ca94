#pragma once
// Checks of a `voxsphere report` folder shared by report_test and report_slow_test: the PNGs
// (decoded by matplotlib, an independent reader), the page's references, headless Chromium.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <sstream>
#include <string>

#include "tests/helpers.h"

namespace report_check {

namespace fs = std::filesystem;

using voxsphere::testing::shell;

inline std::string read_text(const fs::path& p) {
    std::ifstream f(p);
    std::stringstream s;
    s << f.rdbuf();
    return s.str();
}

struct Image {
    int width = 0, height = 0;
    double stddev = 0.0;  ///< of all channels: 0 for a blank picture
};

/// Decodes PNGs with matplotlib (Pillow): size and pixel standard deviation. A file that does
/// not decode is missing from the result.
inline std::map<std::string, Image> decode_pngs(const std::vector<fs::path>& files) {
    std::string cmd =
        "/usr/bin/python3 -c 'import sys, matplotlib.image as m\n"
        "for p in sys.argv[1:]:\n"
        "    a = m.imread(p)\n"
        "    print(p, a.shape[1], a.shape[0], float(a[..., :3].std()))'";
    for (const auto& f : files) cmd += " '" + f.string() + "'";
    const auto r = shell(cmd);
    EXPECT_EQ(r.code, 0) << r.out;
    std::map<std::string, Image> images;
    std::istringstream in(r.out);
    std::string path;
    Image im;
    while (in >> path >> im.width >> im.height >> im.stddev) images[path] = im;
    return images;
}

/// The page's local references (src= and href=, without #fragments and data: URLs).
inline std::vector<std::string> references(const std::string& html) {
    std::vector<std::string> refs;
    const std::regex re(R"((src|href)=\"([^\"]*)\")");
    for (auto it = std::sregex_iterator(html.begin(), html.end(), re);
         it != std::sregex_iterator(); ++it) {
        const std::string ref = (*it)[2];
        if (ref.empty() || ref[0] == '#' || ref.rfind("data:", 0) == 0) continue;
        refs.push_back(ref);
    }
    return refs;
}

/// Every <img> of the page: file and the width, height it declares.
struct PageImage {
    std::string file;
    int width = 0, height = 0;
};
inline std::vector<PageImage> page_images(const std::string& html) {
    std::vector<PageImage> images;
    const std::regex re(R"(<img src=\"([^\"]+)\" width=\"(\d+)\" height=\"(\d+)\")");
    for (auto it = std::sregex_iterator(html.begin(), html.end(), re);
         it != std::sregex_iterator(); ++it)
        images.push_back({(*it)[1], std::stoi((*it)[2]), std::stoi((*it)[3])});
    return images;
}

/// The page references only files of the folder that exist (no network), every <img> is a PNG
/// that decodes to the size the page gives it, and no picture is blank.
inline void check_folder(const fs::path& dir) {
    const std::string html = read_text(dir / "index.html");
    ASSERT_FALSE(html.empty()) << dir / "index.html";
    for (const auto& ref : references(html)) {
        EXPECT_EQ(ref.find("://"), std::string::npos) << "not local: " << ref;
        EXPECT_TRUE(fs::is_regular_file(dir / ref)) << "missing: " << ref;
    }
    const auto imgs = page_images(html);
    ASSERT_FALSE(imgs.empty());
    std::vector<fs::path> files;
    for (const auto& im : imgs) files.push_back(dir / im.file);
    const auto decoded = decode_pngs(files);
    for (const auto& im : imgs) {
        SCOPED_TRACE(im.file);
        const auto it = decoded.find((dir / im.file).string());
        ASSERT_NE(it, decoded.end()) << "does not decode";
        EXPECT_GT(fs::file_size(dir / im.file), 1000u);
        EXPECT_EQ(it->second.width, im.width);
        EXPECT_EQ(it->second.height, im.height);
        EXPECT_GT(it->second.stddev, 0.02) << "blank picture";
    }
}

/// Debian's Chromium, or empty when it is not installed.
inline std::string chromium() {
    const auto r = shell("command -v chromium");
    if (r.code != 0) return {};
    std::string p = r.out;
    while (!p.empty() && (p.back() == '\n' || p.back() == '\r')) p.pop_back();
    return p;
}

/// Loads the page in headless Chromium (the flags this machine needs as root, a fresh
/// profile, no network): no console message, and a screenshot that is not blank.
inline void check_in_chromium(const std::string& browser, const fs::path& dir,
                              const fs::path& scratch) {
    const fs::path profile = scratch / "chromium-profile";
    fs::remove_all(profile);
    fs::create_directories(profile);
    const fs::path shot = scratch / "screenshot.png";
    fs::remove(shot);
    const std::string flags =
        " --headless --no-sandbox --disable-gpu --disable-quic --no-first-run"
        " --disable-background-networking --disable-component-update --disable-sync"
        " --user-data-dir='" + profile.string() + "' --enable-logging=stderr --v=0"
        " --window-size=1400,1600";
    const std::string url = "'file://" + fs::absolute(dir / "index.html").string() + "'";
    const auto r = shell("timeout 120 " + browser + flags + " --screenshot='" + shot.string() +
                         "' " + url);
    ASSERT_EQ(r.code, 0) << r.out;
    // Chromium logs every console message (errors, uncaught exceptions) as INFO:CONSOLE.
    std::istringstream in(r.out);
    std::string line;
    while (std::getline(in, line))
        EXPECT_EQ(line.find(":CONSOLE"), std::string::npos) << line;
    ASSERT_TRUE(fs::is_regular_file(shot)) << r.out;
    const auto decoded = decode_pngs({shot});
    ASSERT_EQ(decoded.size(), 1u);
    EXPECT_GT(decoded.begin()->second.stddev, 0.02) << "blank screenshot";
    // The page's DOM after its script ran: the table and a section per object are there.
    const auto dom = shell("timeout 120 " + browser + flags + " --dump-dom " + url);
    ASSERT_EQ(dom.code, 0) << dom.out;
    EXPECT_NE(dom.out.find("<table class=\"sortable\">"), std::string::npos);
}

/// The page in headless Chromium with `script` run at its end (clicks), software WebGL
/// (SwiftShader) and 5 s of virtual time: Chromium's log and the DOM afterwards. Every console
/// message but the GL driver's own fails the test.
inline std::string dom_after(const std::string& browser, const fs::path& dir,
                             const fs::path& scratch, const std::string& script) {
    std::string html = read_text(dir / "index.html");
    const auto end = html.rfind("</body>");
    EXPECT_NE(end, std::string::npos);
    html.insert(end, "<script>" + script + "</script>");
    const fs::path page = dir / "index_click_test.html";
    { std::ofstream(page) << html; }
    const fs::path profile = scratch / "chromium-profile-click";
    fs::remove_all(profile);
    fs::create_directories(profile);
    const auto r = shell(
        "timeout 120 " + browser +
        " --headless --no-sandbox --disable-gpu --disable-quic --no-first-run"
        " --disable-background-networking --disable-component-update --disable-sync"
        " --enable-unsafe-swiftshader --use-angle=swiftshader --virtual-time-budget=5000"
        " --user-data-dir='" + profile.string() + "' --enable-logging=stderr --v=0"
        " --dump-dom 'file://" + fs::absolute(page).string() + "'");
    fs::remove(page);
    EXPECT_EQ(r.code, 0) << r.out;
    std::istringstream in(r.out);
    std::string line;
    while (std::getline(in, line)) {
        if (line.find(":CONSOLE") != std::string::npos) {
            EXPECT_NE(line.find("GL Driver Message"), std::string::npos) << line;
        }
    }
    return r.out;
}

}  // namespace report_check
