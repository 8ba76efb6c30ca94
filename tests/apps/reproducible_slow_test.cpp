// Same input, same config, same binary: the same store, at any --threads and under any load.
// Real objects of ../shared/data that take the hard path (Paper III weights, the hierarchy,
// auto's later candidates) are mapped by `voxsphere run` with --threads 1, with
// --threads 2, and with --threads 2 beside two processes that keep both cores busy; the stored
// surfaces, maps, coefficients, descriptors, metrics and reasons must be identical bit for bit.
// Every default limit counts work (iterations, rounds), so nothing may differ; a limit in
// seconds would change the maps of the loaded run.
#include <gtest/gtest.h>
#include <signal.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "tests/apps/store_resume_helpers.h"
#include "tests/helpers.h"

namespace voxsphere {
namespace {

struct Object {
    const char* path;  ///< under ../shared/data
    int64_t label;
    const char* why;   ///< the path it takes (with the default config)
};

// Chosen from the repair sample (scripts/bench_hard.sh repair97) and the clustered objects.
const Object kObjects[] = {
    {"cobralab-atlases/colin27-subcortical_labels_striatum-subdivisions.mnc", 105,
     "repaired; harmonic map with 3 flips: the cheap path, the optimizer untangles them"},
    {"cobralab-atlases/colin27-subcortical_FSL_HistThal_HistThal-labels-1mm.nii.gz", 3,
     "repaired; the cheap path gives D_A 0.21: Paper III, then the hierarchy"},
    {"cobralab-atlases/mni_models_nifti_PD25-T1MPRAGE-template-1mm_labels.nii.gz", 92,
     "repaired lace-like label; harmonic map with 399 flips: Paper III, the hierarchy, the area finish"},
    {"cobralab-atlases/hippocampus-subfields_labels_brain5_labels.mnc", 104,
     "clustered (harmonic min ratio 1e-14): Paper III with relaxation"},
    {"niivue-demo-images/torsoLabel.nii.gz", 9, "clustered: Paper III"},
};

template <class T>
bool same_bits(const std::vector<T>& a, const std::vector<T>& b) {
    return a.size() == b.size() &&
           (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0);
}

/// The processes that keep the cores busy while the loaded run maps.
struct Burners {
    std::vector<pid_t> pids;
    explicit Burners(int n) {
        for (int i = 0; i < n; ++i) {
            pid_t pid = fork();
            if (pid == 0) {
                volatile double x = 1.0;
                for (;;) x = x * 1.0000001 + 1e-9;  // until killed
            }
            if (pid > 0) pids.push_back(pid);
        }
    }
    ~Burners() {
        for (const pid_t pid : pids) {
            kill(pid, SIGKILL);
            waitpid(pid, nullptr, 0);
        }
    }
};

}  // namespace

TEST(ReproducibleSlowTest, hard_objects_map_bit_identically_at_any_thread_count_and_load) {
    if (testing::shared_data(kObjects[0].path).empty()) GTEST_SKIP() << "../shared/data absent";
    const auto dir = std::filesystem::temp_directory_path() / "voxsphere_reproducible";
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    const std::string manifest = (dir / "objects.csv").string();
    {
        std::ofstream m(manifest);
        m << "path,label\n";
        for (const auto& o : kObjects) m << testing::shared_data(o.path) << ',' << o.label << '\n';
    }
    struct Run {
        std::string name;
        int threads;
        int burners;
    };
    const std::vector<Run> runs{{"threads1", 1, 0}, {"threads2", 2, 0}, {"threads2_loaded", 2, 2}};
    std::vector<std::map<std::string, engine::ObjectRecord>> stores;
    for (const auto& run : runs) {
        const std::string store = (dir / (run.name + ".h5")).string();
        const std::string log = (dir / (run.name + ".log")).string();
        Burners burners(run.burners);
        const auto child = testing::spawn({"run", manifest, "--out", store, "--threads",
                                           std::to_string(run.threads), "--quiet"},
                                          log);
        ASSERT_GT(child.pid, 0);
        ASSERT_EQ(testing::wait_child(child), 0) << run.name << ": see " << log;
        stores.push_back(testing::read_all(store));
        ASSERT_EQ(stores.back().size(), std::size(kObjects)) << run.name;
    }
    for (const auto& [id, a] : stores[0]) {
        SCOPED_TRACE(id);
        std::printf("%s: %s, %lld vertices, D_A %.4f: %s\n", id.c_str(), a.method.c_str(),
                    static_cast<long long>(a.surface.vertex_count()), a.metrics.area_distortion,
                    a.method_reason.c_str());
        EXPECT_EQ(a.metrics.flips, 0);
        for (size_t k = 1; k < stores.size(); ++k) {
            SCOPED_TRACE(runs[k].name);
            ASSERT_EQ(stores[k].count(id), 1u);
            const auto& b = stores[k].at(id);
            EXPECT_TRUE(same_bits(a.surface.vertices, b.surface.vertices));
            EXPECT_EQ(a.surface.triangles, b.surface.triangles);
            EXPECT_TRUE(same_bits(a.sphere, b.sphere));
            EXPECT_TRUE(same_bits(a.coefficients, b.coefficients));
            EXPECT_TRUE(same_bits(a.normalized_coefficients, b.normalized_coefficients));
            EXPECT_TRUE(same_bits(a.descriptors, b.descriptors));
            EXPECT_EQ(a.method, b.method);
            EXPECT_EQ(a.method_reason, b.method_reason);
            EXPECT_EQ(a.metrics.area_distortion, b.metrics.area_distortion);
            EXPECT_EQ(a.metrics.length_distortion, b.metrics.length_distortion);
            EXPECT_EQ(a.optimize.iterations, b.optimize.iterations);
            EXPECT_EQ(a.optimize.termination, b.optimize.termination);
        }
    }
}

}  // namespace voxsphere
