// `voxsphere experiment` and `voxsphere compare` through the executable: a 3-variant
// experiment on the phantoms equals `run --set` per variant, the figures of `compare` equal the
// stores' `inspect --json` values, a killed experiment resumes to the uninterrupted stores, and
// a bad key is refused before any work.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <regex>
#include <thread>

#include "engine/config.h"
#include "engine/phantoms.h"
#include "tests/apps/store_resume_helpers.h"
#include "tests/helpers.h"

namespace fs = std::filesystem;
using namespace voxsphere;
namespace vt = voxsphere::testing;

namespace {

fs::path dir_for(const std::string& name) { return vt::fresh_dir("experiment", name); }

void write_file(const fs::path& p, const std::string& text) {
    std::ofstream f(p);
    f << text;
}

std::string slurp(const fs::path& p) {
    std::ifstream in(p);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

vt::ShellResult voxsphere_cmd(const std::string& args) {
    return vt::shell(std::string(VOXSPHERE_BINARY) + " " + args);
}

/// Three phantoms as files in `dir`/phantoms.
void write_phantoms(const fs::path& dir) {
    fs::create_directories(dir / "phantoms");
    for (const char* id : {"ellipsoid", "cube_concavity", "bar"})
        io::write_label_image(engine::demo_phantom(id).image,
                              (dir / "phantoms" / (std::string(id) + ".nii.gz")).string());
}

/// The base settings of the tests' experiments: small degrees keep the pipeline quick.
constexpr const char* kQuickSet = R"([set]
"sh.degree" = 8
"sh.error_degrees" = [4, 8]
"descriptors.degree" = 6
)";

/// An experiment of two variants, the defaults ("default") and the area objective ("area").
std::string two_variants(const std::string& name, const std::string& input) {
    return "name = \"" + name + "\"\ninputs = [\"" + input + "\"]\n" + kQuickSet +
           "[[variant]]\nname = \"default\"\n[[variant]]\nname = \"area\"\n"
           "set = {\"optimize.objective\" = \"area\"}\n";
}

/// Three variants: two named, one grid value.
const std::string kThreeVariants = std::string(R"(name = "three"
inputs = ["phantoms/*.nii.gz"]
)") + kQuickSet + R"([[variant]]
name = "harmonic"
set = {"param.method" = "harmonic"}
[[variant]]
name = "area"
set = {optimize = {objective = "area", max_iterations = 300}}
[[variant]]
grid = {"optimize.length_weight" = [2.0]}
)";

double quantile(std::vector<double> v, double q) {
    std::sort(v.begin(), v.end());
    const double pos = q * static_cast<double>(v.size() - 1);
    const auto lo = static_cast<size_t>(pos);
    const size_t hi = std::min(lo + 1, v.size() - 1);
    return v[lo] + (pos - static_cast<double>(lo)) * (v[hi] - v[lo]);
}

}  // namespace

TEST(ExperimentTest, three_variants_on_the_phantoms_equal_run_with_their_settings) {
    const fs::path dir = dir_for("three");
    write_phantoms(dir);
    write_file(dir / "three.toml", kThreeVariants);
    const auto r = voxsphere_cmd("experiment " + (dir / "three.toml").string() + " --out " +
                                 (dir / "out").string() + " --threads 2");
    ASSERT_TRUE(r.code == 0 || r.code == 3) << r.out;
    for (const char* v : {"harmonic", "area", "length_weight-2.0"}) {
        SCOPED_TRACE(v);
        const std::string store = (dir / "out" / (std::string(v) + ".h5")).string();
        ASSERT_TRUE(fs::exists(store)) << r.out;
        EXPECT_EQ(vt::inspect_rows(store).size(), 3u);
        // The store carries its effective config and the experiment's name.
        const io::StoreReader reader(store);
        const auto config = engine::parse_config(reader.config_toml(), store);
        EXPECT_EQ(config.run.experiment, "three");
        EXPECT_EQ(config.run.variant, v);
        EXPECT_EQ(config.sh.degree, 8);
    }
    // The progress lines (at least the last one) name the variant and the object.
    const std::regex last(
        "last (harmonic|area|length_weight-2\\.0)/(ellipsoid|cube_concavity|bar)");
    EXPECT_TRUE(std::regex_search(r.out, last)) << r.out;
    // The "area" variant's store is the one `run` makes with its settings (at another
    // thread count).
    const std::string ref = (dir / "run_area.h5").string();
    const auto run = voxsphere_cmd(
        "run " + (dir / "phantoms").string() + " --out " + ref +
        " --threads 1 --set sh.degree=8 --set 'sh.error_degrees=[4, 8]' --set "
        "descriptors.degree=6 --set optimize.objective=area --set optimize.max_iterations=300");
    ASSERT_EQ(run.code, r.code) << run.out;
    vt::expect_same_objects(vt::read_all((dir / "out" / "area.h5").string()), vt::read_all(ref));
    // Same config hash: `run` on the experiment's store finds every object done.
    const auto resumed = voxsphere_cmd(
        "run " + (dir / "phantoms").string() + " --out " + (dir / "out" / "area.h5").string() +
        " --set sh.degree=8 --set 'sh.error_degrees=[4, 8]' --set descriptors.degree=6 --set "
        "optimize.objective=area --set optimize.max_iterations=300");
    EXPECT_NE(resumed.out.find("0 done, 0 failed, 3 already in the store"), std::string::npos)
        << resumed.out;
    // Rerunning the experiment computes nothing.
    const auto again = voxsphere_cmd("experiment " + (dir / "three.toml").string() + " --out " +
                                     (dir / "out").string());
    EXPECT_EQ(again.code, r.code) << again.out;
    EXPECT_EQ(again.out.find("(3 computed now)"), std::string::npos) << again.out;
    EXPECT_NE(again.out.find("(0 computed now)"), std::string::npos) << again.out;

    // A changed variant is refused, naming it, before any work.
    std::string changed = kThreeVariants;
    changed.replace(changed.find("max_iterations = 300"), 20, "max_iterations = 301");
    write_file(dir / "changed.toml", changed);
    const auto refused = voxsphere_cmd("experiment " + (dir / "changed.toml").string() +
                                       " --out " + (dir / "out").string());
    EXPECT_EQ(refused.code, 1) << refused.out;
    EXPECT_NE(refused.out.find("variant 'area'"), std::string::npos) << refused.out;
    EXPECT_NE(refused.out.find("--overwrite"), std::string::npos) << refused.out;
    EXPECT_EQ(std::count(refused.out.begin(), refused.out.end(), '\n'), 1) << refused.out;

    // compare: its figures are the stores' inspect --json values.
    std::string stores;
    for (const char* v : {"harmonic", "area", "length_weight-2.0"})
        stores += " " + (dir / "out" / (std::string(v) + ".h5")).string();
    const auto cmp = voxsphere_cmd("compare" + stores + " --baseline harmonic --json");
    ASSERT_EQ(cmp.code, 0) << cmp.out;
    const auto j = nlohmann::json::parse(cmp.out);
    EXPECT_EQ(j["baseline"], "harmonic");
    const auto base_rows = vt::inspect_rows((dir / "out" / "harmonic.h5").string());
    ASSERT_EQ(j["stores"].size(), 3u);
    for (const auto& s : j["stores"]) {
        SCOPED_TRACE(s["name"].get<std::string>());
        const auto rows = vt::inspect_rows(s["path"].get<std::string>());
        int64_t done = 0;
        for (const auto& [id, row] : rows) done += row["status"] == "done";
        EXPECT_EQ(s["done"], done);
        EXPECT_EQ(s["failed"], static_cast<int64_t>(rows.size()) - done);
        for (const char* m : {"flips", "area_distortion", "length_distortion",
                              "reconstruction_rms_voxels_L8", "seconds"}) {
            SCOPED_TRACE(m);
            std::vector<double> v;
            for (const auto& [id, row] : rows)
                if (row["status"] == "done" && row[m].is_number()) v.push_back(row[m]);
            ASSERT_FALSE(v.empty());
            const auto& st = s["stats"][m];
            EXPECT_EQ(st["count"], static_cast<int64_t>(v.size()));
            EXPECT_EQ(st["median"].get<double>(), quantile(v, 0.5));
            EXPECT_EQ(st["p90"].get<double>(), quantile(v, 0.9));
            EXPECT_EQ(st["max"].get<double>(), *std::max_element(v.begin(), v.end()));
            if (s["name"] == "harmonic") continue;
            int64_t wins = 0, losses = 0, ties = 0;
            for (const auto& [id, row] : rows) {
                const auto& b = base_rows.at(id);
                if (row["status"] != "done" || b["status"] != "done") continue;
                const double x = row[m], y = b[m];
                const bool tie = std::abs(x - y) <= 1e-9 * std::max(std::abs(x), std::abs(y));
                (tie ? ties : x < y ? wins : losses) += 1;
            }
            const auto& p = s["paired"][m];
            EXPECT_EQ(p["wins"], wins);
            EXPECT_EQ(p["losses"], losses);
            EXPECT_EQ(p["ties"], ties);
        }
    }
    // The tables and pictures.
    const fs::path pics = dir / "compare";
    const auto out = voxsphere_cmd("compare" + stores + " --out-dir " + pics.string());
    ASSERT_EQ(out.code, 0) << out.out;
    for (const char* f : {"compare.tsv", "paired.tsv", "compare.json", "index.html",
                          "box_area_distortion.png", "scatter_area_distortion_rms.png"})
        EXPECT_TRUE(fs::exists(pics / f)) << f << "\n" << out.out;
    const std::string tsv = slurp(pics / "compare.tsv");
    EXPECT_NE(tsv.find("area\t"), std::string::npos) << tsv;
    // An unknown metric or baseline is one line and exit code 1.
    const auto bad = voxsphere_cmd("compare" + stores + " --metrics no_such_metric");
    EXPECT_EQ(bad.code, 1);
    EXPECT_NE(bad.out.find("no_such_metric"), std::string::npos) << bad.out;
    const auto nobase = voxsphere_cmd("compare" + stores + " --baseline nope");
    EXPECT_EQ(nobase.code, 1);
    EXPECT_NE(nobase.out.find("--baseline nope"), std::string::npos) << nobase.out;
}

TEST(ExperimentTest, bad_keys_are_refused_before_any_work) {
    const fs::path dir = dir_for("bad");
    write_phantoms(dir);
    struct Case {
        const char* body;
        const char* expect;
    };
    const Case cases[] = {
        {"[[variant]]\nname = \"a\"\nset = {\"optimize.objectiv\" = \"area\"}\n",
         "variant 'a': optimize.objectiv: unknown key"},
        {"[[variant]]\nname = \"a\"\nset = {\"optimize.objective\" = \"aera\"}\n",
         "optimize.objective"},
        {"[[variant]]\ngrid = {\"optimize.length_wieght\" = [0.1, 1.0]}\n",
         "optimize.length_wieght: unknown key"},
        {"[set]\n\"sh.degre\" = 3\n[[variant]]\nname = \"a\"\n", "set: sh.degre: unknown key"},
        {"colour = 1\n[[variant]]\nname = \"a\"\n", "colour: unknown key"},
        {"[[variant]]\nname = \"a\"\n[[variant]]\nname = \"a\"\n", "used twice"},
        {"", "no [[variant]]"},
        {"[[variant]]\nname = \"a\"\nset = {\"sh.degree\" = \"high\"}\n", "sh.degree"},
        {"[[variant]]\nname = \"a\"\nset = {\"convex.refine_cap\" = 1}\n",
         "variant 'a': convex.refine_cap: retired"},
        {"[[variant]]\nname = \"a\"\nset = 3\n", "variant 'a': expected a table"},
        {"[[variant]]\nname = \"a\"\nset = {\"run.threads\" = 1}\n", "run.threads"},
    };
    int k = 0;
    for (const auto& c : cases) {
        SCOPED_TRACE(c.expect);
        const fs::path file = dir / ("bad" + std::to_string(k) + ".toml");
        const fs::path out = dir / ("out" + std::to_string(k++));
        write_file(file, std::string("name = \"bad\"\ninputs = [\"phantoms\"]\n") + c.body);
        const auto r = voxsphere_cmd("experiment " + file.string() + " --out " + out.string());
        EXPECT_EQ(r.code, 1) << r.out;
        EXPECT_NE(r.out.find(file.string()), std::string::npos) << r.out;
        EXPECT_NE(r.out.find(c.expect), std::string::npos) << r.out;
        EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
        EXPECT_FALSE(fs::exists(out)) << "nothing ran";
    }
    const auto missing = voxsphere_cmd("experiment " + (dir / "none.toml").string() +
                                       " --out " + (dir / "o").string());
    EXPECT_EQ(missing.code, 1) << missing.out;
    EXPECT_NE(missing.out.find("none.toml"), std::string::npos) << missing.out;
}

TEST(ExperimentTest, killed_experiment_resumes_to_the_uninterrupted_stores) {
    const fs::path dir = dir_for("kill");
    io::write_label_image(vt::box_grid(80, 5), (dir / "boxes.nii.gz").string());
    write_file(dir / "kill.toml", two_variants("kill", "boxes.nii.gz"));
    auto args = [&](const std::string& out) {
        return std::vector<std::string>{"experiment", (dir / "kill.toml").string(), "--out",
                                        (dir / out).string(), "--threads", "2"};
    };
    const auto t0 = std::chrono::steady_clock::now();
    const int ref_code = vt::wait_child(vt::spawn(args("ref"), (dir / "ref.log").string()));
    const double ref_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    ASSERT_TRUE(ref_code == 0 || ref_code == 3) << slurp(dir / "ref.log");
    std::mt19937_64 rng(3);
    for (int k = 0; k < 3; ++k) {
        const auto child = vt::spawn(args("killed"), (dir / "killed.log").string());
        ASSERT_GT(child.pid, 0);
        const double fraction = 0.15 + 0.5 * static_cast<double>(rng() % 1000) / 1000.0;
        std::this_thread::sleep_for(std::chrono::duration<double>(fraction * ref_seconds));
        ::kill(child.pid, SIGKILL);
        const int code = vt::wait_child(child);
        if (code != -SIGKILL) break;  // it finished before the kill
        for (const char* v : {"default", "area"}) {
            const std::string store = (dir / "killed" / (std::string(v) + ".h5")).string();
            if (!fs::exists(store)) continue;
            int64_t duplicates = -1;
            ASSERT_NO_THROW(static_cast<void>(vt::read_all(store, &duplicates))) << v;
            EXPECT_EQ(duplicates, 0) << v;
        }
    }
    // What the stores hold before the last run: the last run computes only the rest.
    int64_t held = 0;
    for (const char* v : {"default", "area"}) {
        const std::string store = (dir / "killed" / (std::string(v) + ".h5")).string();
        if (fs::exists(store)) held += static_cast<int64_t>(vt::read_all(store).size());
    }
    EXPECT_GT(held, 0) << "the kills left committed objects to resume from";
    const auto last = vt::shell(std::string(VOXSPHERE_BINARY) + " experiment " +
                                (dir / "kill.toml").string() + " --out " +
                                (dir / "killed").string() + " --threads 1");
    ASSERT_EQ(last.code, ref_code) << last.out;
    int64_t computed = 0;
    const std::regex now(R"(\((\d+) computed now\))");
    for (auto it = std::sregex_iterator(last.out.begin(), last.out.end(), now);
         it != std::sregex_iterator(); ++it)
        computed += std::stoll((*it)[1].str());
    EXPECT_EQ(computed, 2 * 80 - held) << last.out;
    for (const char* v : {"default", "area"}) {
        SCOPED_TRACE(v);
        const auto a = vt::read_all((dir / "ref" / (std::string(v) + ".h5")).string());
        const auto b = vt::read_all((dir / "killed" / (std::string(v) + ".h5")).string());
        EXPECT_EQ(a.size(), 80u);
        vt::expect_same_objects(a, b);
    }
}

TEST(ExperimentTest, report_of_several_stores_has_the_comparison) {
    const fs::path dir = dir_for("report");
    fs::create_directories(dir / "phantoms");
    io::write_label_image(engine::demo_phantom("ellipsoid").image,
                          (dir / "phantoms" / "ellipsoid.nii.gz").string());
    write_file(dir / "two.toml", two_variants("two", "phantoms"));
    const auto r = voxsphere_cmd("experiment " + (dir / "two.toml").string() + " --out " +
                                 (dir / "out").string() + " --threads 2 --quiet");
    ASSERT_EQ(r.code, 0) << r.out;
    const std::string a = (dir / "out" / "default.h5").string(),
                      b = (dir / "out" / "area.h5").string();
    const auto rep = voxsphere_cmd("report " + a + " " + b + " --out " + (dir / "rep").string() +
                                   " --no-initial-map --no-3d --quiet");
    ASSERT_EQ(rep.code, 0) << rep.out;
    const std::string page = slurp(dir / "rep" / "index.html");
    EXPECT_NE(page.find("comparison of the stores"), std::string::npos);
    EXPECT_NE(page.find("src=\"compare/box_area_distortion.png\""), std::string::npos);
    EXPECT_NE(page.find("src=\"compare/scatter_area_distortion_rms.png\""), std::string::npos);
    EXPECT_TRUE(fs::exists(dir / "rep" / "compare" / "box_area_distortion.png"));
    // The same table as compare prints (its JSON is the report's compare/compare.json).
    const auto cmp = voxsphere_cmd("compare " + a + " " + b + " --json");
    ASSERT_EQ(cmp.code, 0) << cmp.out;
    auto stored = nlohmann::json::parse(slurp(dir / "rep" / "compare" / "compare.json"));
    for (auto& s : stored["stores"]) s.erase("values");
    EXPECT_EQ(stored["stores"][1]["stats"], nlohmann::json::parse(cmp.out)["stores"][1]["stats"]);
    EXPECT_EQ(stored["stores"][1]["paired"],
              nlohmann::json::parse(cmp.out)["stores"][1]["paired"]);
}
