// The clustered objects of ../shared/data: those whose harmonic map has min area ratio < 1e-6
// (connectivity 6, default config; the list below was selected by running the harmonic method
// over the whole data and is checked again here). The criterion per object: after Paper II
// (cluster_resolve) or Paper III (convex) the min area ratio is at least 10⁴× the harmonic
// map's, the map has 0 flips, and the optimizer from it reaches 0 flips with D_A ≤ 0.1. An
// object whose harmonic map is not clustered in auto's sense (min ratio ≥ auto.cluster_ratio)
// needs neither: auto maps it by the cheap path (harmonic + optimize), which must then reach
// 0 flips with D_A ≤ 0.1. The results depend on the code only (no time budget, thread-count
// independent), so the test demands every object; the README has the per-object table. It
// also holds what Paper II guarantees on every object (the min ratio never falls, no flip where
// the harmonic map had none).
#include <gtest/gtest.h>

#include <cstdio>
#include <exception>
#include <map>
#include <string>
#include <vector>

#include "engine/config.h"
#include "io/image_io.h"
#include "stages/metrics.h"
#include "stages/pipeline.h"
#include "tests/helpers.h"

using namespace voxsphere;

namespace {

struct Object {
    const char* path;  ///< under ../shared/data
    int64_t label;
};

const Object kObjects[] = {
    {"cobralab-atlases/cerebellum_labels_brain2_labels.mnc", 1},
    {"cobralab-atlases/cerebellum_labels_brain5_labels.mnc", 102},
    {"cobralab-atlases/colin27-subcortical_FSL_HistThal_HistThal-labels-2mm.nii.gz", 76},
    {"cobralab-atlases/hippocampus-subfields_labels_brain5_labels.mnc", 104},
    {"cobralab-atlases/hippocampus-whitematter_labels_brain2_labels.mnc", 11},
    {"cobralab-atlases/hippocampus-whitematter_labels_brain2_labels.mnc", 33},
    {"cobralab-atlases/hippocampus-whitematter_labels_brain5_labels.mnc", 104},
    {"cobralab-atlases/mni_models_nifti_PD25-T1MPRAGE-template-1mm_labels.nii.gz", 90},
    {"cobralab-atlases/mni_models_nifti_colin27_t1_tal_hires_labels.nii.gz", 2},
    {"cobralab-atlases/mni_models_nifti_colin27_t1_tal_hires_labels.nii.gz", 9},
    {"cobralab-atlases/mni_models_nifti_colin27_t1_tal_lin_labels.nii.gz", 9},
    {"debian-mricron-data/AICHAmc.nii.gz", 83},
    {"debian-mricron-data/HarvardOxford-cort-maxprob-thr0-1mm.nii.gz", 45},
    {"debian-mricron-data/aal.nii.gz", 4},
    {"debian-mricron-data/aal.nii.gz", 31},
    {"debian-mricron-data/aal.nii.gz", 49},
    {"debian-mricron-data/aal.nii.gz", 59},
    {"debian-mricron-data/brodmann.nii.gz", 47},
    {"debian-mricron-data/inia19-NeuroMaps.nii.gz", 37},
    {"debian-mricron-data/inia19-NeuroMaps.nii.gz", 87},
    {"debian-mricron-data/inia19-NeuroMaps.nii.gz", 180},
    {"debian-mricron-data/inia19-NeuroMaps.nii.gz", 1037},
    {"debian-mricron-data/inia19-NeuroMaps.nii.gz", 1065},
    {"debian-mricron-data/inia19-NeuroMaps.nii.gz", 1180},
    {"debian-mricron-data/inia19-NeuroMaps.nii.gz", 1416},
    {"debian-mricron-data/inia19-NeuroMaps.nii.gz", 1490},
    {"debian-mricron-data/jhu189.nii.gz", 41},
    {"debian-mricron-data/jhu189.nii.gz", 42},
    {"debian-mricron-data/jhu189.nii.gz", 53},
    {"debian-mricron-data/jhu189.nii.gz", 138},
    {"niivue-demo-images/aparc.a2009s+aseg.mgz", 16},
    {"niivue-demo-images/torsoLabel.nii.gz", 2},
    {"niivue-demo-images/torsoLabel.nii.gz", 9},
    {"totalsegmentator-examples/example_seg.nii.gz", 64},
    {"totalsegmentator-examples/example_seg_dicom.nii.gz", 117},
    {"totalsegmentator-examples/example_seg_fast_force_split.nii.gz", 64},
    {"totalsegmentator-examples/example_seg_mr.nii.gz", 5},
};

engine::ObjectRecord map_of(const engine::LabelImage& image, int64_t label,
                            const std::string& method, bool optimize) {
    engine::Config config;
    config.param.method = method;
    config.optimize.enabled = optimize;
    config.sh.degree = 1;
    config.sh.error_degrees = {1};
    config.descriptors.enabled = false;
    engine::ObjectRecord r;
    try {
        stages::run_pipeline(image, label, config, r);
    } catch (const std::exception& e) {  // a map with flips fails the metrics stage
        r.reason = e.what();
        if (r.failed_stage.empty()) r.failed_stage = "?";
    }
    return r;
}

}  // namespace

TEST(ClustersSharedDataSlowTest, paper_ii_or_iii_resolve_the_clustered_real_objects) {
    if (voxsphere::testing::shared_data(kObjects[0].path).empty())
        GTEST_SKIP() << "../shared/data absent";
    std::map<std::string, engine::LabelImage> images;
    std::vector<std::string> missed;
    int passed = 0;
    for (const auto& o : kObjects) {
        const std::string name = std::string(o.path) + " label " + std::to_string(o.label);
        SCOPED_TRACE(name);
        const auto path = voxsphere::testing::shared_data(o.path);
        ASSERT_FALSE(path.empty()) << name;
        if (!images.count(path)) {
            images.clear();  // one image at a time (the list is grouped by file)
            images.emplace(path, io::read_label_image(path));
        }
        const auto& image = images.at(path);
        const auto h = map_of(image, o.label, "harmonic", false);
        // The selection: a harmonic map with min ratio < 1e-6 (flipped or not).
        ASSERT_EQ(h.sphere.size(), h.surface.vertices.size()) << name << ": " << h.reason;
        const auto hm =
            stages::compute_map_metrics(h.surface.vertices, h.surface.triangles, h.sphere);
        const double r0 = hm.area_ratio_min;
        EXPECT_LT(r0, 1e-6) << name;
        char head[96];
        std::snprintf(head, sizeof head, ": harmonic %.2e (%lld flips)", r0,
                      static_cast<long long>(hm.flips));
        std::string line = name + head;
        bool ok = false;
        if (r0 >= engine::Config{}.automatic.cluster_ratio) {
            const auto cheap = map_of(image, o.label, "auto", true);
            char buffer[128];
            std::snprintf(buffer, sizeof buffer, " | auto's cheap path: D_A %.3f, %lld flips",
                          cheap.metrics.area_distortion,
                          static_cast<long long>(cheap.metrics.flips));
            line += buffer;
            const std::string& why = cheap.method_reason;
            ok = cheap.failed_stage.empty() && cheap.metrics.flips == 0 &&
                 cheap.metrics.area_distortion <= 0.1 && why.size() >= 10 &&
                 why.compare(why.size() - 10, 10, ": harmonic") == 0;
        }
        for (const char* method : {"cluster_resolve", "convex"}) {
            const auto m = map_of(image, o.label, method, false);
            const auto& c = m.clusters;
            const double gain = c.area_ratio_min_after / c.area_ratio_min_before;
            char buffer[160];
            std::snprintf(buffer, sizeof buffer, " | %s %.2e (%.2gx, %lld flips)", method,
                          c.area_ratio_min_after, gain, static_cast<long long>(c.flips_after));
            line += buffer;
            if (std::string(method) == "cluster_resolve") {
                EXPECT_GE(gain, 1.0) << name << ": Paper II lowered the min ratio";
                if (hm.flips == 0) {
                    EXPECT_EQ(c.flips_after, 0) << name << ": Paper II flipped a flip-free map";
                }
            }
            if (!(gain >= 1e4 && c.flips_after == 0)) continue;
            const auto opt = map_of(image, o.label, method, true);
            std::snprintf(buffer, sizeof buffer, " -> optimized D_A %.3f, %lld flips",
                          opt.metrics.area_distortion, static_cast<long long>(opt.metrics.flips));
            line += buffer;
            if (opt.failed_stage.empty() && opt.metrics.flips == 0 &&
                opt.metrics.area_distortion <= 0.1)
                ok = true;
        }
        std::printf("%s%s\n", line.c_str(), ok ? "" : "  MISSED");
        if (ok) ++passed;
        else missed.push_back(name);
    }
    std::printf("criterion met on %d of %zu objects\n", passed, std::size(kObjects));
    std::string list;
    for (const auto& m : missed) list += "\n  " + m;
    EXPECT_EQ(missed.size(), 0u) << missed.size() << " objects miss the criterion:" << list;
}
