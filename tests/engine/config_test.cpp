#include "engine/config.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "engine/errors.h"

using namespace voxsphere::engine;

namespace {

std::string write_temp(const std::string& name, const std::string& text) {
    const auto p = std::filesystem::temp_directory_path() / ("voxsphere_config_" + name);
    std::ofstream(p) << text;
    return p.string();
}

std::string expect_config_error(const std::function<void()>& f) {
    try {
        f();
    } catch (const ConfigError& e) {
        return e.what();
    }
    ADD_FAILURE() << "expected a ConfigError";
    return {};
}

}  // namespace

TEST(ConfigTest, shipped_default_file_equals_built_in_defaults) {
    const Config loaded = load_config(std::string(VOXSPHERE_SOURCE_DIR) + "/configs/default.toml");
    EXPECT_EQ(to_toml(loaded), to_toml(Config{}));
}

TEST(ConfigTest, toml_round_trip) {
    Config c;
    apply_override(c, "sh.degree=30");
    apply_override(c, "param.method=harmonic");
    apply_override(c, "input.labels=[3, 17]");
    apply_override(c, "param.tolerance=1e-9");
    apply_override(c, "run.progress=false");
    const Config back = load_config(write_temp("round.toml", to_toml(c)));
    EXPECT_EQ(back.sh.degree, 30);
    EXPECT_EQ(back.param.method, "harmonic");
    EXPECT_EQ(back.input.labels, (std::vector<int64_t>{3, 17}));
    EXPECT_DOUBLE_EQ(back.param.tolerance, 1e-9);
    EXPECT_FALSE(back.run.progress);
    EXPECT_EQ(to_toml(back), to_toml(c));
}

TEST(ConfigTest, overrides_are_checked) {
    Config c;
    EXPECT_NE(expect_config_error([&] { apply_override(c, "nosuch.key=1"); }).find("nosuch.key"),
              std::string::npos);
    EXPECT_NE(expect_config_error([&] { apply_override(c, "sh.degree=abc"); })
                  .find("expected an integer"),
              std::string::npos);
    EXPECT_NE(expect_config_error([&] { apply_override(c, "input.connectivity=18"); })
                  .find("must be 6 or 26"),
              std::string::npos);
    EXPECT_NO_THROW(apply_override(c, "param.method=hierarchy"));
    EXPECT_NE(expect_config_error([&] { apply_override(c, "hierarchy.level_fraction=0"); })
                  .find("hierarchy.level_fraction"),
              std::string::npos);
    EXPECT_NE(expect_config_error([&] { apply_override(c, "hierarchy.final_objective=x"); })
                  .find("hierarchy.final_objective"),
              std::string::npos);
    EXPECT_NE(expect_config_error([&] { apply_override(c, "param.method=bogus"); })
                  .find("unknown method"),
              std::string::npos);
    EXPECT_NE(expect_config_error([&] { apply_override(c, "sh.degree"); }).find("key=value"),
              std::string::npos);
    // Error degrees above sh.degree are skipped, not refused: --set sh.degree=12 alone is valid.
    Config d;
    d.sh.degree = 4;
    EXPECT_NO_THROW(validate(d));
    EXPECT_NO_THROW(apply_override(c, "sh.degree=12"));
    d.sh.error_degrees = {5, -1};
    EXPECT_NE(expect_config_error([&] { validate(d); }).find("sh.error_degrees"),
              std::string::npos);
}

TEST(ConfigTest, descriptor_keys_are_checked) {
    Config c;
    EXPECT_EQ(c.descriptors.kind, "aligned");
    for (const char* kind : {"aligned", "normalized_energies", "singular_values", "energies"})
        EXPECT_NO_THROW(apply_override(c, std::string("descriptors.kind=") + kind));
    EXPECT_NE(expect_config_error([&] { apply_override(c, "descriptors.kind=pca"); })
                  .find("descriptors.kind: must be aligned, normalized_energies"),
              std::string::npos);
    EXPECT_NO_THROW(apply_override(c, "descriptors.aligned_degree=5"));
    EXPECT_EQ(c.descriptors.aligned_degree, 5);
    for (const char* bad : {"descriptors.aligned_degree=0", "descriptors.aligned_degree=21"})
        EXPECT_NE(expect_config_error([&] { apply_override(c, bad); })
                      .find("descriptors.aligned_degree"),
                  std::string::npos);
    EXPECT_NO_THROW(apply_override(c, "descriptors.shape_weight=0"));
    EXPECT_NE(expect_config_error([&] { apply_override(c, "descriptors.shape_weight=-1"); })
                  .find("descriptors.shape_weight"),
              std::string::npos);
    EXPECT_EQ(c.descriptors.aligned_degree, 5);  // unchanged by the refused overrides
}

TEST(ConfigTest, file_errors_name_file_and_key) {
    const auto bad_syntax = write_temp("syntax.toml", "[sh\ndegree = 3\n");
    EXPECT_NE(expect_config_error([&] { (void)load_config(bad_syntax); }).find(bad_syntax),
              std::string::npos);
    const auto unknown = write_temp("unknown.toml", "[sh]\ndegre = 3\n");
    const auto msg = expect_config_error([&] { (void)load_config(unknown); });
    EXPECT_NE(msg.find(unknown), std::string::npos);
    EXPECT_NE(msg.find("sh.degre"), std::string::npos);
    const auto wrong_type = write_temp("type.toml", "[run]\nprogress = 1\n");
    EXPECT_NE(expect_config_error([&] { (void)load_config(wrong_type); }).find("true or false"),
              std::string::npos);
}

// Retired keys: a file or --set naming one is an error that names the key and says why; the
// config a store keeps may still hold them (older stores stay readable), and there they are
// skipped.
TEST(ConfigTest, retired_keys_are_errors_in_files_and_skipped_in_stored_configs) {
    for (const char* key : {"optimize.time_budget", "hierarchy.time_budget",
                            "convex.refine_time_budget", "convex.refine_rounds",
                            "convex.resolve_after"}) {
        SCOPED_TRACE(key);
        Config c;
        const auto msg = expect_config_error([&] { apply_override(c, std::string(key) + "=30"); });
        EXPECT_NE(msg.find(key), std::string::npos) << msg;
        EXPECT_NE(msg.find("retired"), std::string::npos) << msg;
        const std::string section(key, std::string(key).find('.'));
        const std::string name(std::string(key).substr(section.size() + 1));
        const std::string text = "[" + section + "]\n" + name + " = 30.0\n";
        const auto file = write_temp("retired.toml", text);
        const auto file_msg = expect_config_error([&] { (void)load_config(file); });
        EXPECT_NE(file_msg.find("retired"), std::string::npos) << file_msg;
        EXPECT_NE(file_msg.find(file), std::string::npos) << file_msg;
        const Config stored = parse_config(text + "[sh]\ndegree = 24\n", "store: config");
        Config expected;
        expected.sh.degree = 24;
        EXPECT_EQ(to_toml(stored), to_toml(expected));
    }
}

// Every default limit counts work: the one time limit, auto.time_budget, is off by default.
TEST(ConfigTest, no_default_limit_is_measured_in_time) {
    const Config c;
    EXPECT_EQ(c.automatic.time_budget, 0.0);
    const std::string text = to_toml(c);
    EXPECT_EQ(text.find("time_budget"), text.find("time_budget = 0"));
    EXPECT_EQ(text.find("time_budget"), text.rfind("time_budget"));  // one key
}
