// voxsphere: segmented 3D images → surfaces → bijective sphere maps → spherical harmonics.
#include <CLI/CLI.hpp>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "apps/commands.h"
#include "apps/mpi.h"
#include "engine/config.h"
#include "engine/errors.h"
#include "engine/memory.h"

using namespace voxsphere;

namespace {

constexpr const char* kExitCodes =
    "Exit codes: 0 every object done; 1 the run failed as a whole (config, input paths, store "
    "I/O, all objects failed); 2 bad command line; 3 completed, some objects failed (see their "
    "failure records: voxsphere inspect STORE).";

struct ConfigArgs {
    std::string config_file;
    std::vector<std::string> sets;
    int threads = -1;
    int connectivity = 0;
    bool binary = false;
    std::string labels;
};

void add_config_options(CLI::App* cmd, ConfigArgs& a) {
    cmd->add_option("--config", a.config_file, "TOML config file (default: built-in defaults, "
                                               "as in configs/default.toml)");
    cmd->add_option("--set", a.sets, "Override a config key (repeatable), e.g. --set sh.degree=30")
        ->allow_extra_args(false);
    cmd->add_option("--threads", a.threads, "Worker threads (0 = all cores)");
    cmd->add_option("--connectivity", a.connectivity,
                    "Object connectivity: 6 (default, background 26) or 26 (SPHARM-PDM)")
        ->check(CLI::IsMember({6, 26}));
}

engine::Config make_config(const ConfigArgs& a) {
    engine::Config c = a.config_file.empty() ? engine::Config{} : engine::load_config(a.config_file);
    for (const auto& s : a.sets) engine::apply_override(c, s);
    if (a.threads >= 0) c.run.threads = a.threads;
    if (a.connectivity != 0) c.input.connectivity = a.connectivity;
    if (a.binary) c.input.binary = true;
    if (!a.labels.empty()) {
        c.input.labels.clear();
        std::stringstream ss(a.labels);
        std::string item;
        while (std::getline(ss, item, ',')) {
            try {
                size_t used = 0;
                const long long v = std::stoll(item, &used);
                if (used != item.size() || v <= 0) throw std::invalid_argument(item);
                c.input.labels.push_back(v);
            } catch (const std::exception&) {
                throw engine::ConfigError("--labels: '" + item + "' is not a positive label");
            }
        }
    }
    engine::validate(c);
    return c;
}

}  // namespace

namespace {

/// "4G", "512M", "1.5G", "300000K" or bytes → MiB (rounded up); throws ConfigError.
int64_t parse_memory_mib(const std::string& text) {
    size_t used = 0;
    double value = 0;
    try {
        value = std::stod(text, &used);
    } catch (const std::exception&) {
        used = 0;
    }
    std::string unit = text.substr(used);
    double factor = 1.0 / (1024.0 * 1024.0);  // bytes
    if (unit == "K" || unit == "k" || unit == "KiB") factor = 1.0 / 1024.0;
    else if (unit == "M" || unit == "m" || unit == "MiB") factor = 1.0;
    else if (unit == "G" || unit == "g" || unit == "GiB") factor = 1024.0;
    else if (unit == "T" || unit == "t" || unit == "TiB") factor = 1024.0 * 1024.0;
    else if (!unit.empty()) used = 0;
    if (used == 0 || !(value > 0) || value * factor > 1e12)
        throw engine::ConfigError("--memory-limit: '" + text +
                                  "' is not a size such as 4G or 512M");
    return static_cast<int64_t>(std::ceil(value * factor));
}

}  // namespace

int main(int argc, char** argv) {
    voxsphere::engine::configure_allocator();
    const apps::Mpi mpi(&argc, &argv);
    CLI::App app{"voxsphere: spherical parameterization and SPHARM shape description of "
                 "segmented 3D objects"};
    app.footer(kExitCodes);
    app.require_subcommand(1);
    app.fallthrough();  // --quiet may follow the subcommand
    app.set_version_flag("--version", VOXSPHERE_VERSION);
    bool quiet = false;
    app.add_flag("--quiet,-q", quiet, "No progress or summary on stderr");

    ConfigArgs run_cfg, demo_cfg;
    apps::RunRequest run;
    auto* run_cmd = app.add_subcommand("run", "Parameterize every object of the inputs into a store");
    run_cmd->add_option("inputs", run.inputs, "Image files, folders (recursive) or CSV manifests")
        ->required();
    run_cmd->add_option("--out,-o", run.store, "HDF5 store to write")->required();
    run_cmd->add_flag("--overwrite", run.overwrite,
                      "Replace an existing store (else a store of the same config is resumed: "
                      "its objects are skipped; one of another config is refused)");
    run_cmd->add_option("--new-experiment", run.experiment,
                        "Keep this run beside the store's results, as STORE.experiments/NAME.h5 "
                        "(rerun with the same NAME to resume it)");
    std::string memory_limit;
    run_cmd->add_option("--memory-limit", memory_limit,
                        "Memory budget of the objects in flight, e.g. 4G, 512M (run.memory_limit_mib)");
    run_cmd->add_flag("--binary", run_cfg.binary, "All non-zero voxels of an image are one object");
    run_cmd->add_option("--labels", run_cfg.labels, "Only these labels, e.g. 3,17");
    add_config_options(run_cmd, run_cfg);
    run_cmd->footer(kExitCodes);

    apps::ExperimentRequest experiment;
    auto* experiment_cmd = app.add_subcommand(
        "experiment", "Run every variant of an experiment file (configs/experiments/) over the "
                      "same objects into DIR/<variant>.h5 (resumable)");
    experiment_cmd->add_option("file", experiment.file, "Experiment file (TOML)")->required();
    experiment_cmd->add_option("inputs", experiment.inputs,
                               "Image files, folders or CSV manifests (default: the file's "
                               "inputs)");
    experiment_cmd->add_option("--out,-o", experiment.out_dir, "Output folder")->required();
    experiment_cmd->add_option("--threads", experiment.threads, "Worker threads (0 = all cores)")
        ->check(CLI::Range(0, 4096));
    experiment_cmd->add_flag("--overwrite", experiment.overwrite,
                             "Replace the variants' stores (else they are resumed; a store of "
                             "another config is refused)");
    experiment_cmd->footer(kExitCodes);

    apps::CompareRequest compare;
    auto* compare_cmd = app.add_subcommand(
        "compare", "Compare stores of the same objects (an experiment's variants): per-variant "
                   "statistics and per-object wins and losses against a baseline");
    compare_cmd->add_option("stores", compare.stores, "HDF5 stores (the first is the default "
                                                      "baseline)")
        ->required();
    compare_cmd->add_option("--baseline", compare.baseline,
                            "The baseline: a store's variant name (file name without .h5) or "
                            "path");
    compare_cmd->add_option("--metrics", compare.metrics,
                            "inspect --json fields to compare, e.g. --metrics "
                            "flips,area_distortion (default: flips, D_A, D_L, the fit RMS at "
                            "each error degree, seconds, iterations)")
        ->delimiter(',');
    compare_cmd->add_flag("--json", compare.json, "One JSON object");
    compare_cmd->add_option("--out-dir", compare.out_dir,
                            "Write compare.tsv, paired.tsv and the pictures (box plots, D_A "
                            "against the RMS) here");
    compare_cmd->footer(kExitCodes);

    std::string demo_dir = "voxsphere-demo";
    auto* demo_cmd = app.add_subcommand(
        "demo", "Run the built-in phantoms (ellipsoid, cube_concavity, bar, bent_bar, "
                "protrusions) and print their metrics");
    demo_cmd->add_option("--out,-o", demo_dir, "Output folder (phantoms/, demo.h5, report/)")
        ->capture_default_str();
    bool demo_stress = false;
    demo_cmd->add_flag("--stress", demo_stress,
                       "The hierarchy's stress set instead (bars 1:20 and 1:40, U, spiral ramp, "
                       "eight arms, thin plate, hand)");
    int64_t demo_generate = 0;
    uint64_t demo_seed = 1;
    demo_cmd->add_option("--generate", demo_generate,
                         "Only write N phantoms of varied shapes and sizes (2k-30k vertices) to "
                         "DIR/generated/ with a manifest DIR/generated/manifest.csv (for "
                         "scripts/bench_batch.sh), then stop")
        ->check(CLI::Range(int64_t{1}, int64_t{10000000}));
    demo_cmd->add_option("--seed", demo_seed, "Seed of --generate")->capture_default_str();
    std::vector<double> demo_vertices{2000, 30000};
    demo_cmd->add_option("--vertex-range", demo_vertices,
                         "Surface sizes of --generate: LO,HI vertices (log-uniform)")
        ->delimiter(',')
        ->expected(2)
        ->capture_default_str();
    bool demo_report = true;
    demo_cmd->add_flag("--no-report{false}", demo_report,
                       "Do not write the HTML report (DIR/report/index.html)");
    add_config_options(demo_cmd, demo_cfg);
    demo_cmd->footer(kExitCodes);

    std::string inspect_store, inspect_id;
    bool inspect_json = false;
    auto* inspect_cmd = app.add_subcommand("inspect", "Print a store's index or one object");
    inspect_cmd->add_option("store", inspect_store, "HDF5 store")->required();
    inspect_cmd->add_option("id", inspect_id, "Object id");
    inspect_cmd->add_flag("--json", inspect_json, "One JSON object per line");
    inspect_cmd->footer(kExitCodes);

    apps::ExportRequest ex;
    std::string what = "surface,sphere";
    auto* export_cmd = app.add_subcommand("export", "Write an object's meshes and coefficients");
    export_cmd->add_option("store", ex.store, "HDF5 store")->required();
    export_cmd->add_option("id", ex.id, "Object id (or --all)");
    export_cmd->add_flag("--all", ex.all, "Every object of the store that is done");
    export_cmd->add_option("--subdiv", ex.subdiv,
                           "spharm-pdm: SPHARM-PDM's subdivLevel n of the icosahedron of the "
                           "_SPHARM meshes (10n^2+2 points)")
        ->capture_default_str()
        ->check(CLI::Range(1, 1000));
    export_cmd->add_option("--what", what,
                           "Comma list of surface, sphere, reconstruction, coefficients, kernel "
                           "(voxel list CSV and NIfTI mask; param.method=starshaped), repair "
                           "(topology-repaired mask as NIfTI and its changed voxels as CSV)")
        ->capture_default_str();
    export_cmd->add_option("--degree", ex.degree, "Reconstruction degree (default: fitted)");
    export_cmd->add_option("--level", ex.level,
                           "Icosphere level of the reconstruction mesh (10*4^level+2 vertices; "
                           "default: the store's sh.reconstruction_level)")
        ->check(CLI::Range(0, 8));
    export_cmd->add_option("--format", ex.format,
                           "Mesh format: ply, obj or vtk (legacy ASCII); spharm-pdm: SPHARM-PDM's "
                           "files (_surf.vtk, _para.vtk, _SPHARM.coef/.vtk, "
                           "_SPHARM_ellalign.coef/.vtk; --what is ignored)")
        ->capture_default_str()
        ->check(CLI::IsMember({"ply", "obj", "vtk", "spharm-pdm"}));
    export_cmd->add_option("--out-dir", ex.out_dir, "Output folder")->required();
    export_cmd->footer(kExitCodes);

    std::string evaluate_surface, evaluate_sphere;
    int32_t evaluate_degree = -1;
    bool evaluate_json = false;
    auto* evaluate_cmd = app.add_subcommand(
        "evaluate", "Measure a sphere map made by any tool (e.g. SPHARM-PDM's _surf.vtk and "
                    "_para.vtk): flips, D_A, area ratios, D_L and the SH fit error, as the store "
                    "measures its own maps");
    evaluate_cmd->add_option("surface", evaluate_surface, "Surface mesh (vtk, ply or obj)")
        ->required();
    evaluate_cmd->add_option("sphere", evaluate_sphere,
                             "Its map: a mesh with the same points in the same order, on the "
                             "unit sphere")
        ->required();
    evaluate_cmd->add_option("--degree", evaluate_degree,
                             "SH degree of the fit (default: sh.degree's default, 20)")
        ->check(CLI::Range(0, 200));
    evaluate_cmd->add_flag("--json", evaluate_json, "One JSON object");
    evaluate_cmd->footer(kExitCodes);

    apps::QueryRequest query;
    auto* query_cmd = app.add_subcommand(
        "query", "The objects of a store most similar to a stored object or a new image "
                 "(exact k-nearest neighbours over the store's descriptors; aligned ones by the "
                 "minimum over the sign patterns of their frame)");
    query_cmd->add_option("store", query.store, "HDF5 store")->required();
    auto* query_id = query_cmd->add_option("--id", query.id, "Query by a stored object");
    auto* query_input = query_cmd->add_option(
        "--input", query.input, "Query by an image, run through the store's pipeline config");
    query_id->excludes(query_input);
    query_cmd->add_option("--label", query.label, "Label of the --input image (default: its "
                                                  "only label)")
        ->needs(query_input);
    query_cmd->add_option("-k", query.k, "Neighbours to return")
        ->capture_default_str()
        ->check(CLI::Range(1, 1000000));
    query_cmd->add_option("--metric", query.metric, "Distance: l2 or cosine")
        ->capture_default_str()
        ->check(CLI::IsMember({"l2", "cosine"}));
    query_cmd->add_flag("--json", query.json, "One JSON object per neighbour and line");
    query_cmd->add_flag("--mirror", query.mirror,
                        "Aligned descriptors: allow reflections (a left/right mirror image)");
    query_cmd->add_flag("--explain", query.explain,
                        "Per hit, the distance's parts: size, shape, low degrees (1-2), high "
                        "degrees (they add up to the distance)");
    query_cmd->add_option("--refine", query.refine,
                          "Aligned descriptors: re-rank the K nearest by the "
                          "distance refined over rotations of the aligned frame (degrees 1-5)")
        ->check(CLI::NonNegativeNumber);
    query_cmd->add_flag("--approximate", query.approximate,
                        "Search the approximate index STORE.ivf (voxsphere index; l2 only)");
    query_cmd->add_option("--nprobe", query.nprobe, "Lists probed by --approximate (per sign-pattern query)")
        ->capture_default_str()
        ->check(CLI::Range(1, 1 << 20));
    query_cmd->footer(kExitCodes);

    std::string index_store;
    int32_t index_nlist = 1024;
    auto* index_cmd = app.add_subcommand(
        "index", "Build the approximate descriptor index STORE.ivf (FAISS IVF-Flat, l2)");
    index_cmd->add_option("store", index_store, "HDF5 store")->required();
    index_cmd->add_option("--nlist", index_nlist, "Inverted lists (about sqrt(objects) to "
                                                   "4 sqrt(objects))")
        ->capture_default_str()
        ->check(CLI::Range(1, 1 << 20));
    index_cmd->footer(kExitCodes);

    apps::StatsRequest stats;
    auto* stats_cmd = app.add_subcommand(
        "stats", "Mean shapes per group: mean normalized coefficients and reconstructions");
    stats_cmd->add_option("store", stats.store, "HDF5 store")->required();
    stats_cmd->add_option("--group-by", stats.group_by,
                          "Index column: label, source, method, or a metadata column of the "
                          "run's CSV manifest")
        ->capture_default_str();
    stats_cmd->add_option("--out-dir", stats.out_dir,
                          "Write <column>_<group>.mean.coefficients.csv and .mean_L<N>.<fmt>");
    stats_cmd->add_option("--level", stats.level, "Icosphere level of the mean reconstructions")
        ->check(CLI::Range(0, 8));
    stats_cmd->add_option("--format", stats.format, "Mesh format: ply or obj")
        ->capture_default_str()
        ->check(CLI::IsMember({"ply", "obj"}));
    stats_cmd->add_flag("--json", stats.json, "One JSON object per group and line");
    stats_cmd->footer(kExitCodes);

    std::string compact_store;
    auto* compact_cmd = app.add_subcommand(
        "compact", "Merge the objects an interrupted run committed (STORE.parts/) into STORE");
    compact_cmd->add_option("store", compact_store, "HDF5 store")->required();
    compact_cmd->footer(kExitCodes);

    apps::ReportRequest report;
    auto* report_cmd = app.add_subcommand(
        "report", "HTML report of a store: the run's table, maps, area plots, reconstructions; "
                  "with several stores also their comparison");
    std::vector<std::string> report_stores;
    report_cmd->add_option("stores", report_stores,
                           "HDF5 store; more stores of the same objects add a comparison "
                           "section (as voxsphere compare)")
        ->required();
    report_cmd->add_option("--baseline", report.baseline,
                           "Baseline of the comparison (default: the first store)");
    report_cmd->add_option("--out,-o", report.out_dir, "Output folder (index.html, img/)")
        ->required();
    report_cmd->add_option("--ids", report.ids, "Only these objects, e.g. --ids a,b")
        ->delimiter(',');
    report_cmd->add_option("--level", report.level,
                           "Icosphere level of the reconstructions shown")
        ->capture_default_str()
        ->check(CLI::Range(1, 6));
    report_cmd->add_flag("--no-initial-map{false}", report.initial_map,
                         "Do not compute and draw the harmonic initial map");
    report_cmd->add_flag("--no-3d{false}", report.view3d,
                         "No interactive 3D view (three.js) in the page");
    report_cmd->footer(kExitCodes);

    try {
        app.parse(argc, argv);
    } catch (const CLI::CallForHelp& e) {
        return app.exit(e);
    } catch (const CLI::CallForAllHelp& e) {
        return app.exit(e);
    } catch (const CLI::CallForVersion& e) {
        return app.exit(e);
    } catch (const CLI::ParseError& e) {
        app.exit(e);
        return apps::kExitUsage;
    }

    try {
        if (*run_cmd) {
            run.config = make_config(run_cfg);
            if (!memory_limit.empty()) run.config.run.memory_limit_mib = parse_memory_mib(memory_limit);
            run.quiet = quiet;
            run.mpi = &mpi;
            return apps::run_command(run);
        }
        if (*experiment_cmd) {
            experiment.quiet = quiet;
            return apps::experiment_command(experiment);
        }
        if (*compare_cmd) {
            compare.quiet = quiet;
            return apps::compare_command(compare);
        }
        if (*demo_cmd && demo_generate > 0)
            return apps::generate_command(demo_dir, demo_generate, demo_seed, demo_vertices[0],
                                          demo_vertices[1], quiet);
        if (*demo_cmd)
            return apps::demo_command(demo_dir, make_config(demo_cfg), quiet, demo_stress,
                                      demo_report);
        if (*inspect_cmd) return apps::inspect_command(inspect_store, inspect_id, inspect_json);
        if (*query_cmd) {
            if (query.id.empty() && query.input.empty()) {
                std::fprintf(stderr, "voxsphere query: give --id ID or --input FILE\n");
                return apps::kExitUsage;
            }
            query.quiet = quiet;
            return apps::query_command(query);
        }
        if (*report_cmd) {
            report.quiet = quiet;
            report.store = report_stores.front();
            report.compare.assign(report_stores.begin() + 1, report_stores.end());
            return apps::report_command(report);
        }
        if (*stats_cmd) return apps::stats_command(stats);
        if (*compact_cmd) return apps::compact_command(compact_store, quiet);
        if (*index_cmd) return apps::index_command(index_store, index_nlist, quiet);
        if (*evaluate_cmd)
            return apps::evaluate_command(evaluate_surface, evaluate_sphere, evaluate_degree,
                                          evaluate_json);
        if (*export_cmd) {
            ex.what.clear();
            std::stringstream ss(what);
            std::string item;
            while (std::getline(ss, item, ',')) ex.what.push_back(item);
            return apps::export_command(ex);
        }
    } catch (const std::exception& e) {
        std::fprintf(stderr, "voxsphere: %s\n", e.what());
        return apps::kExitError;
    }
    return apps::kExitUsage;
}
