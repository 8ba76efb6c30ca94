// SPHARM-PDM's .coef files (io/spharm_coef.h): round trip, its layout, a file SPHARM-PDM wrote,
// and malformed files.
#include "io/spharm_coef.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <random>
#include <sstream>

#include "engine/errors.h"
#include "tests/helpers.h"

namespace voxsphere::io {
namespace {

std::string write_text(const std::string& name, const std::string& text) {
    const auto p = (voxsphere::testing::scratch_dir("spharm_coef_test") / name).string();
    std::ofstream(p) << text;
    return p;
}

std::string read_text(const std::string& path) {
    std::ifstream in(path);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

TEST(SpharmCoefTest, round_trip_in_spharm_pdm_layout) {
    std::mt19937_64 rng(3);
    std::uniform_real_distribution<double> u(-100.0, 100.0);
    std::vector<double> c(3 * 16);
    for (auto& v : c) v = u(rng);
    c[5] = -1e-7;  // small values keep fifteen decimals
    const auto p = (voxsphere::testing::scratch_dir("spharm_coef_test") / "r.coef").string();
    write_spharm_coef(p, c);
    const SpharmCoef back = read_spharm_coef(p);
    EXPECT_EQ(back.degree, 3);
    ASSERT_EQ(back.coefficients.size(), c.size());
    for (size_t i = 0; i < c.size(); ++i) EXPECT_NEAR(back.coefficients[i], c[i], 1e-15 * 100);
    const std::string text = read_text(p);
    EXPECT_EQ(text.rfind("{ 16,{", 0), 0u) << text.substr(0, 40);
    EXPECT_EQ(text.substr(text.size() - 2), "}}");
    EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 15);  // ",\n" between triples
    EXPECT_THROW(write_spharm_coef(p, std::vector<double>(3 * 5)), engine::InvalidInput);
}

TEST(SpharmCoefTest, reads_a_file_spharm_pdm_wrote) {
    const std::string path =
        voxsphere::testing::shared_data("debian-insighttoolkit5-examples/case0_hippoL.coef");
    if (path.empty()) GTEST_SKIP() << "../shared/data/debian-insighttoolkit5-examples is absent";
    const SpharmCoef c = read_spharm_coef(path);
    EXPECT_EQ(c.degree, 12);
    ASSERT_EQ(c.coefficients.size(), 3u * 169u);
    EXPECT_DOUBLE_EQ(c.coefficients[0], 40.594449);
    EXPECT_DOUBLE_EQ(c.coefficients[2], 67.877145);
    EXPECT_DOUBLE_EQ(c.coefficients[3 * 168 + 2], 0.037105);
}

TEST(SpharmCoefTest, malformed_files_fail_with_one_line_naming_the_file) {
    const std::pair<const char*, const char*> cases[] = {
        {"empty.coef", ""},
        {"header.coef", "169,{1, 2, 3}}"},
        {"count.coef", "{ 3,{1, 2, 3},\n{1, 2, 3},\n{1, 2, 3}}"},
        {"short.coef", "{ 4,{1, 2, 3},\n{1, 2, 3}}"},
        {"number.coef", "{ 1,{1, x, 3}}"},
        {"pair.coef", "{ 1,{1, 2}}"},
        {"trailing.coef", "{ 1,{1, 2, 3}} more"},
        {"unclosed.coef", "{ 1,{1, 2, 3}"},
    };
    for (const auto& [name, text] : cases) {
        SCOPED_TRACE(name);
        const std::string p = write_text(name, text);
        try {
            (void)read_spharm_coef(p);
            ADD_FAILURE() << "read a malformed file";
        } catch (const engine::IoError& e) {
            const std::string what = e.what();
            EXPECT_EQ(what.find(p), 0u) << what;
            EXPECT_EQ(what.find('\n'), std::string::npos) << what;
        }
    }
    EXPECT_THROW((void)read_spharm_coef("/nonexistent/x.coef"), engine::IoError);
    // Whitespace anywhere, as SPHARM-PDM's reader allows.
    const SpharmCoef ok = read_spharm_coef(write_text("spaces.coef", "  {1 , { 1 ,2, 3 } } \n"));
    EXPECT_EQ(ok.degree, 0);
    EXPECT_EQ(ok.coefficients, (std::vector<double>{1, 2, 3}));
}

}  // namespace
}  // namespace voxsphere::io
