// Topology repair on real data (issue #9, label "slow"): every label of
// ../shared/data/cobralab-atlases and debian-mricron-data/aal.nii.gz that STATS.tsv calls not
// genus 0 under (6,26) (g0 = 0; 626 objects). First the repair alone (default repair.mode =
// minimal): the Euler number before repair equals STATS.tsv's chi6 where the set is the same,
// every result is a ball, and the share that is genus 0 within the budget with Dice ≥ 0.97 is
// at least what was measured (README). Then the whole pipeline with the default config
// (param.method = auto) on a fixed sample (every fourth object of those with fewer than 30,000
// voxels, files in name order, labels in STATS.tsv order, less five lace-like sheets: 97 objects,
// ~1,600 object-seconds measured in session 17); the whole set is
// scripts/repair_shared_data.sh (hours). Per-object lines go to
// $TMPDIR/voxsphere_repair_only.tsv and $TMPDIR/voxsphere_repair_shared_data.tsv.
#include <gtest/gtest.h>

#include <tbb/parallel_for.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>

#include "engine/errors.h"
#include "io/image_io.h"
#include "stages/extract.h"
#include "stages/pipeline.h"
#include "stages/repair.h"
#include "tests/helpers.h"

namespace voxsphere {
namespace {

struct Target {
    int64_t label = 0;
    int64_t chi6 = 0;
    int64_t filled = 0;  ///< STATS.tsv: voxels of the filled largest component
};

struct Outcome {
    std::string id;
    bool done = false;
    std::string reason;
    engine::RepairReport repair;
    int64_t flips = -1;
    int64_t vertices = 0;
    std::string method;
    double seconds = 0.0;
};

/// The (file, label, chi6) of STATS.tsv rows of the atlases with g0 = 0; empty root: no data.
std::map<std::string, std::vector<Target>> targets(std::string& root) {
    std::map<std::string, std::vector<Target>> by_file;
    const auto stats_path = testing::shared_data("STATS.tsv");
    if (stats_path.empty()) return by_file;
    root = stats_path.substr(0, stats_path.size() - std::string("STATS.tsv").size());
    std::ifstream stats(stats_path);
    std::string line;
    std::getline(stats, line);
    while (std::getline(stats, line)) {
        std::vector<std::string> cells;
        std::stringstream ss(line);
        std::string cell;
        while (std::getline(ss, cell, '\t')) cells.push_back(cell);
        if (cells.size() < 19) continue;
        const std::string& file = cells[0];
        const bool wanted = file.rfind("cobralab-atlases/", 0) == 0 ||
                            file == "debian-mricron-data/aal.nii.gz";
        if (wanted && cells[18] == "0")
            by_file[file].push_back({std::stoll(cells[3]), std::stoll(cells[9]), std::stoll(cells[8])});
    }
    return by_file;
}

// The repair alone (extract → repair, default config): Euler numbers agree with STATS.tsv, at
// least 95 % become genus 0 within the budget with Dice ≥ 0.97. Lines to
// $TMPDIR/voxsphere_repair_only.tsv.
TEST(RepairSharedDataSlowTest, repair_figures_of_non_genus0_atlas_labels) {
    std::string root;
    const auto by_file = targets(root);
    if (by_file.empty()) GTEST_SKIP() << "../shared/data absent";
    const engine::Config config;
    const auto tsv = std::filesystem::temp_directory_path() / "voxsphere_repair_only.tsv";
    std::ofstream report(tsv);
    report << "object\tvoxels\thandles\tcavities\tadded\tremoved\tpieces\tdice\tmode\tseconds\n";
    int64_t total = 0, good = 0, other_set = 0, five_percent = 0, changed = 0;
    double seconds = 0.0;
    for (const auto& [file, list] : by_file) {
        const auto image = io::read_label_image(root + file);
        const auto boxes = stages::label_boxes(image);
        std::vector<engine::RepairReport> out(list.size());
        tbb::parallel_for(size_t{0}, list.size(), [&](size_t i) {
            const auto box = std::find_if(boxes.begin(), boxes.end(),
                                          [&](const auto& b) { return b.label == list[i].label; });
            stages::ExtractOptions e;
            const auto mask = stages::extract_object(image, list[i].label, e, &*box).mask;
            stages::RepairOptions o;
            const auto start = std::chrono::steady_clock::now();
            const auto r = stages::repair_topology(mask, o);
            out[i] = r.report;
            out[i].seconds =
                std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
            EXPECT_TRUE(stages::voxel_topology(r.mask, 6).is_ball()) << file << ":" << list[i].label;
        });
        for (size_t i = 0; i < list.size(); ++i) {
            const auto& p = out[i];
            // The same set as STATS.tsv's (it is not where the image reader differs: see
            // README): the same Euler number.
            if (p.voxels_before == list[i].filled)
                EXPECT_EQ(p.euler_before, list[i].chi6) << file << ":" << list[i].label;
            else
                ++other_set;
            report << file << ":" << list[i].label << '\t' << p.voxels_before << '\t'
                   << p.handles_before << '\t' << p.cavities_before << '\t' << p.voxels_added
                   << '\t' << p.voxels_removed << '\t' << p.pieces << '\t' << p.dice << '\t'
                   << p.mode << '\t' << p.seconds << '\n';
            ++total;
            seconds += p.seconds;
            // The default budget (repair.min_dice = 0.97) is the Dice bound itself.
            const bool ok = p.changed_fraction <= config.repair.max_changed_fraction &&
                            p.dice >= config.repair.min_dice && p.dice >= 0.97;
            good += ok ? 1 : 0;
            // The example budget, 5 % of the voxels changed (the default before
            // session 11), for comparison with the earlier figures.
            five_percent += p.changed_fraction <= 0.05 && p.dice >= 0.97 ? 1 : 0;
            changed += p.voxels_added + p.voxels_removed;
        }
    }
    std::printf("%lld objects (%lld read as another set than STATS.tsv's), %lld genus 0 within "
                "the budget (Dice >= 0.97), %lld of them within 5 %% changed voxels; %lld voxels "
                "changed in all; repair %.1f s in all; lines: %s\n",
                static_cast<long long>(total), static_cast<long long>(other_set),
                static_cast<long long>(good), static_cast<long long>(five_percent),
                static_cast<long long>(changed), seconds, tsv.c_str());
    // The issue asks 95 %. Measured (README, session 10 with the single-voxel moves): 604 of
    // 626 (96.5 %) with Dice >= 0.97, the default budget; 583 (93.1 %) within 5 % changed voxels
    // (before the moves: 571 and 562); the others are thin lace-like labels with more handles
    // than the Dice bound allows changed voxels. What was measured is asserted, with one object
    // of slack.
    EXPECT_EQ(total, 626);
    EXPECT_GE(good, 603);
    EXPECT_GE(five_percent, 582);
}

// The whole pipeline, default config (param.method = auto), on the fixed sample (file comment).
TEST(RepairSharedDataSlowTest, non_genus0_atlas_labels_become_genus0_and_parameterize) {
    std::string root;
    auto by_file = targets(root);
    if (by_file.empty()) GTEST_SKIP() << "../shared/data absent";
    // The sample: every fourth object of those with < 30,000 voxels (files by name, labels in
    // STATS.tsv order), less five of the six lace-like hippocampal sheets it holds (labels 6 and
    // 106 of the hippocampus atlases: chi6 < -150, 150-290 handles, 21k-27k voxels). Measured in
    // session 17: the six took 2,005 of the sample's 3,593 object-seconds (245-396 s each, all
    // mapped with 0 flips); CI ran 69 minutes. hippocampus-whitematter brain1 label 6 (245 s)
    // stays as their witness; the others are scripts/repair_shared_data.sh's (the whole set).
    size_t small = 0;
    for (auto& [file, list] : by_file) {
        std::vector<Target> kept;
        const bool witness = file.find("hippocampus-whitematter_labels_brain1_") != std::string::npos;
        for (const auto& t : list)
            if (t.filled < 30'000 && small++ % 4 == 0 &&
                (t.chi6 >= -150 || t.filled <= 20'000 || witness))
                kept.push_back(t);
        list = std::move(kept);
    }
    std::erase_if(by_file, [](const auto& f) { return f.second.empty(); });
    engine::Config config;
    config.descriptors.enabled = false;
    ASSERT_EQ(config.param.method, "auto");    // the default
    ASSERT_EQ(config.repair.mode, "minimal");  // the default
    std::vector<Outcome> all;
    // Smallest files first (progress lines per object as each file completes).
    std::vector<std::pair<int64_t, std::string>> order;
    for (const auto& [file, list] : by_file) {
        int64_t voxels = 0;
        for (const auto& t : list) voxels += t.filled;
        order.emplace_back(voxels, file);
    }
    std::sort(order.begin(), order.end());
    for (const auto& [file_voxels, file] : order) {
        const auto& targets = by_file.at(file);
        const auto image = io::read_label_image(root + file);
        const auto boxes = stages::label_boxes(image);
        std::vector<Outcome> out(targets.size());
        tbb::parallel_for(size_t{0}, targets.size(), [&](size_t i) {
            const auto& t = targets[i];
            const auto box = std::find_if(boxes.begin(), boxes.end(),
                                          [&](const auto& b) { return b.label == t.label; });
            engine::ObjectRecord r;
            Outcome& o = out[i];
            o.id = file + ":" + std::to_string(t.label);
            try {
                stages::run_pipeline(image, t.label, config, r, box == boxes.end() ? nullptr : &*box);
                o.done = true;
            } catch (const std::exception& e) {
                o.reason = r.failed_stage + ": " + e.what();
            }
            o.repair = r.repair;
            o.flips = o.done ? r.metrics.flips : -1;
            o.vertices = r.surface.vertex_count();
            o.method = r.method;
            for (const auto& s : r.timings) o.seconds += s.seconds;
        });
        for (size_t i = 0; i < targets.size(); ++i) {
            const auto& o = out[i];
            std::printf("object %s %s flips %lld dice %.4f +%lld -%lld %s %.1f s %s\n",
                        o.id.c_str(), o.done ? "done" : "failed", static_cast<long long>(o.flips),
                        o.repair.dice, static_cast<long long>(o.repair.voxels_added),
                        static_cast<long long>(o.repair.voxels_removed), o.repair.mode.c_str(),
                        o.seconds, o.reason.c_str());
            all.push_back(std::move(out[i]));
        }
        std::fflush(stdout);
    }

    const auto tsv = std::filesystem::temp_directory_path() / "voxsphere_repair_shared_data.tsv";
    std::ofstream report(tsv);
    report << "object\tstatus\tvoxels\thandles\tcavities\tadded\tremoved\tdice\tmode\tflips\t"
              "vertices\tmethod\trepair_seconds\tseconds\treason\n";
    int64_t good = 0, over_budget = 0, flipped = 0;
    std::map<std::string, int64_t> methods;
    std::vector<double> dice;
    for (const auto& o : all) {
        const auto& p = o.repair;
        report << o.id << '\t' << (o.done ? "done" : "failed") << '\t' << p.voxels_before << '\t'
               << p.handles_before << '\t' << p.cavities_before << '\t' << p.voxels_added << '\t'
               << p.voxels_removed << '\t' << p.dice << '\t' << p.mode << '\t' << o.flips << '\t'
               << o.vertices << '\t' << o.method << '\t' << p.seconds << '\t' << o.seconds << '\t'
               << o.reason << '\n';
        if (p.ran && p.repaired) dice.push_back(p.dice);
        const bool ok = o.done && o.flips == 0 && p.repaired && p.dice >= 0.97;
        good += ok ? 1 : 0;
        if (ok) ++methods[o.method];
        over_budget += o.reason.find("over budget") != std::string::npos ? 1 : 0;
        flipped += o.reason.find("flipped") != std::string::npos ? 1 : 0;
    }
    std::sort(dice.begin(), dice.end());
    auto q = [&](double f) {
        return dice.empty() ? 0.0 : dice[static_cast<size_t>(f * static_cast<double>(dice.size() - 1))];
    };
    std::printf("%zu objects, %lld genus 0 + Dice >= 0.97 + 0 flips (%.1f %%); Dice min %.4f, "
                "5 %% %.4f, median %.4f; per-object lines: %s\n",
                all.size(), static_cast<long long>(good),
                100.0 * static_cast<double>(good) / static_cast<double>(all.size()), q(0.0),
                q(0.05), q(0.5), tsv.c_str());
    for (const auto& o : all)
        if (!o.done) std::printf("failed %s: %s\n", o.id.c_str(), o.reason.c_str());
    std::printf("%lld over the repair budget, %lld with flipped triangles; methods of the good:",
                static_cast<long long>(over_budget), static_cast<long long>(flipped));
    for (const auto& [m, n] : methods) std::printf(" %s %lld", m.c_str(), static_cast<long long>(n));
    std::printf("\n");
    // Measured (README, session 11 with the Dice budget and auto's retry): 96 of the 102 genus 0
    // with Dice >= 0.97 and 0 flips (6 over the budget, 0 with flips; without the retry 94 and 2
    // with flips; session 10 with the 5 % budget: 90, 11, 1); the 5 sheets left out since
    // session 18 were among the good: 91 of 97, asserted with one object of slack. The whole set
    // is scripts/repair_shared_data.sh (README "Topology repair").
    EXPECT_EQ(all.size(), size_t{97});
    EXPECT_GE(good, 90);
}

// auto's retry (auto.retry_untangle_rounds): the repaired lace-like atlas labels that kept
// flipped triangles through every candidate with the defaults of session 10 (61-3,073 flips;
// README "Topology repair"). Measured in session 11: 5 of the 7 then map with 0 flips; without
// the retry PD25-T1MPRAGE-1mm label 92 keeps its flips. Session 15 (warm-started refinement
// solves): tal_nlin_sym_09a label 11 maps without the retry (convex + optimize, 0 flips), the
// retry maps 5 of the other 6 (HistThal-2mm 110 keeps 1,379 flips). Session 17 (the max-min
// relaxation of the Paper II / III maps, relax.*): tal_nlin_asym_09c label 92 maps without the
// retry too (cluster_resolve), the retry maps 3 of the other 5, and tal_nlin_sym_09c label 11
// keeps 1 flip after it: 5 of the 7 mapped (6 before). Session 22 (flip tests by
// engine::orientation, no phantom flips from rounding): all 7 map with 0 flips, 6 of them in the
// first pass; tal_nlin_sym_09c label 11 still needs the retry (92 flips before it). The two
// HistThal labels end at D_A 9.97 and 7.64 (flip-free, but far from area-preserving).
TEST(RepairSharedDataSlowTest, auto_retry_maps_lace_like_labels_left_tangled) {
    std::string root;
    if (targets(root).empty()) GTEST_SKIP() << "../shared/data absent";
    const std::pair<const char*, int64_t> objects[] = {
        {"colin27-subcortical_FSL_HistThal_HistThal-labels-2mm.nii.gz", 109},
        {"colin27-subcortical_FSL_HistThal_HistThal-labels-2mm.nii.gz", 110},
        {"mni_models_nifti_PD25-T1MPRAGE-template-1mm_labels.nii.gz", 96},
        {"mni_models_nifti_PD25-T1MPRAGE-template-1mm_labels.nii.gz", 92},
        {"mni_models_nifti_mni_icbm152_t1_tal_nlin_asym_09c_labels.nii.gz", 92},
        {"mni_models_nifti_mni_icbm152_t1_tal_nlin_sym_09a_labels.nii.gz", 11},
        {"mni_models_nifti_mni_icbm152_t1_tal_nlin_sym_09c_labels.nii.gz", 11}};
    engine::Config config;
    config.descriptors.enabled = false;
    config.sh.degree = 1;
    config.sh.error_degrees = {1};
    // The retry itself is tested: no per-object time bound (under load these objects take
    // minutes, and a spent auto.time_budget would leave the retry out).
    config.automatic.time_budget = 0.0;
    ASSERT_GT(config.automatic.retry_untangle_rounds, config.optimize.untangle_rounds);
    std::vector<engine::ObjectRecord> records(std::size(objects));
    std::vector<std::string> errors(std::size(objects));
    tbb::parallel_for(size_t{0}, std::size(objects), [&](size_t i) {
        const auto image =
            io::read_label_image(root + "cobralab-atlases/" + objects[i].first);
        try {
            stages::run_pipeline(image, objects[i].second, config, records[i]);
        } catch (const std::exception& e) {
            errors[i] = e.what();
        }
    });
    int64_t mapped = 0, retried_to_0 = 0;
    for (size_t i = 0; i < std::size(objects); ++i) {
        const auto& r = records[i];
        std::printf("%s:%lld %s flips %lld D_A %.3f %s | %s\n", objects[i].first,
                    static_cast<long long>(objects[i].second),
                    errors[i].empty() ? "done" : "failed", static_cast<long long>(r.metrics.flips),
                    r.metrics.area_distortion, r.method.c_str(), r.method_reason.c_str());
        // Either the first pass maps it, or the retry ran (its reason says so).
        const bool retried = r.method_reason.find("flips left: auto again") != std::string::npos;
        const bool ok = errors[i].empty() && r.metrics.flips == 0;
        EXPECT_TRUE(ok || retried) << r.method_reason;
        mapped += ok ? 1 : 0;
        retried_to_0 += ok && retried ? 1 : 0;
    }
    // Measured 6 (session 15), 5 (session 17), 6 (session 20: tal_nlin_sym_09c 11 maps again
    // with the relaxation's joint moves), 7 (session 22): one of slack.
    EXPECT_GE(mapped, 6);
    // Measured 5 (session 15), 3 in session 17 (two of the seven map in the first pass now), 4
    // in session 20, 1 in session 22: the retry must still map one that the first pass leaves
    // tangled.
    EXPECT_GE(retried_to_0, 1);

    engine::Config once = config;
    once.automatic.retry_untangle_rounds = 0;
    // Without the retry the label that needed it fails (PD25-T1MPRAGE 92 until session 21).
    const auto image = io::read_label_image(root + "cobralab-atlases/" + objects[6].first);
    engine::ObjectRecord r;
    EXPECT_THROW(stages::run_pipeline(image, objects[6].second, once, r), engine::NumericalError);
    EXPECT_GT(r.metrics.flips, 0);
}

}  // namespace
}  // namespace voxsphere
