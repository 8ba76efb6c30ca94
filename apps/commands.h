#pragma once
/// The subcommands of the voxsphere executable (DESIGN §5).
#include <cstdint>
#include <exception>
#include <string>
#include <vector>

#include "engine/config.h"
#include "engine/object_record.h"

namespace voxsphere::apps {

/// Exit codes, documented in --help.
enum ExitCode : int {
    kExitOk = 0,             ///< every object done
    kExitError = 1,          ///< the run failed as a whole (config, input paths, store I/O)
    kExitUsage = 2,          ///< bad command line
    kExitObjectsFailed = 3,  ///< the run completed, but some objects have failure records
};

class Mpi;

/// What a run did, for a caller that is not the command line (the Python binding).
struct RunCounts {
    int64_t done = 0, failed = 0;             ///< objects this run computed
    int64_t skipped = 0, skipped_failed = 0;  ///< already in the store (resumed), of them failures
    double seconds = 0.0;                     ///< wall time of the run's graph
    std::string store;                        ///< the main file (the experiment's, if any)
    std::exception_ptr error;                 ///< what failed the run as a whole, or null
};

struct RunRequest {
    std::vector<std::string> inputs;
    std::string store;
    std::string experiment;  ///< --new-experiment NAME: STORE.experiments/NAME.h5
    engine::Config config;
    bool overwrite = false;
    bool quiet = false;
    const Mpi* mpi = nullptr;  ///< the MPI world when run under mpirun (apps/mpi.h); null: none
    /// When set, filled with the run's counts; a failure of the whole run (exit code 1 with an
    /// exception) is kept in counts->error instead of printed, and so is nothing else about it.
    RunCounts* counts = nullptr;
};

/// `voxsphere run`: every object of every input into the store; returns an ExitCode. A store
/// that exists is resumed (its objects are skipped) if its config hash matches, else refused
/// (io/run_store.h); `overwrite` replaces it.
int run_command(const RunRequest& request);

struct ExperimentRequest {
    std::string file;                 ///< the experiment file (apps/experiment.h)
    std::vector<std::string> inputs;  ///< empty: the file's `inputs`
    std::string out_dir;              ///< DIR: DIR/<variant>.h5
    int32_t threads = -1;             ///< −1: the config's run.threads
    bool overwrite = false;
    bool quiet = false;
};
/// `voxsphere experiment FILE [INPUT...] --out DIR`: every variant over the same objects into
/// DIR/<variant>.h5, one task graph over (object, variant) pairs; resumable like `run` (each
/// store is the one `run` makes with the variant's config). Returns an ExitCode.
int experiment_command(const ExperimentRequest& request);

struct CompareRequest {
    std::vector<std::string> stores;
    std::string baseline;              ///< a variant's name (or store path); "" = the first
    std::vector<std::string> metrics;  ///< `inspect --json` fields; empty: the defaults
    bool json = false;
    std::string out_dir;               ///< "" = no TSV and pictures
    bool quiet = false;
};
/// `voxsphere compare STORE... [--baseline NAME] [--metrics …] [--json] [--out-dir DIR]`.
int compare_command(const CompareRequest& request);

/// `voxsphere demo`: writes the phantoms to DIR/phantoms/<id>.nii.gz, runs them into
/// DIR/demo.h5, prints the metrics table and (unless !report) writes the run's HTML report to
/// DIR/report/index.html (report_command) and prints its path.
/// `stress`: the hierarchy's stress set (engine::stress_phantoms) instead of the demo phantoms.
int demo_command(const std::string& dir, engine::Config config, bool quiet, bool stress = false,
                 bool report = true);

/// `voxsphere compact STORE`: merges committed parts into the main file (io/run_store.h).
int compact_command(const std::string& store, bool quiet);

/// `voxsphere demo --generate N --out DIR`: writes engine::generated_phantom 0..N−1 as
/// DIR/generated/<id>.nii.gz and the manifest DIR/generated/manifest.csv (path, id, shape).
int generate_command(const std::string& dir, int64_t count, uint64_t seed, double min_vertices,
                     double max_vertices, bool quiet);

/// `voxsphere inspect STORE [ID] [--json]`.
int inspect_command(const std::string& store, const std::string& id, bool json);

struct ExportRequest {
    std::string store, id, out_dir, format = "ply";  ///< format: ply, obj, vtk or spharm-pdm
    bool all = false;     ///< every object that is done (instead of `id`)
    int32_t subdiv = 10;  ///< spharm-pdm: SPHARM-PDM's subdivLevel of its icosahedron
    std::vector<std::string> what{"surface", "sphere"};
    int32_t degree = -1;  ///< reconstruction degree; −1 = the fitted degree
    int32_t level = -1;   ///< icosphere level of the reconstruction; −1 = the store's config
};
/// `voxsphere export STORE (ID | --all) ...`; `--format spharm-pdm` writes SPHARM-PDM's file
/// set per object (apps/spharm_export.h) and ignores `what`. With --all, objects that failed
/// are named on stderr and skipped (exit code kExitObjectsFailed).
int export_command(const ExportRequest& request);

struct QueryRequest {
    std::string store;
    std::string id;     ///< query by a stored object ...
    std::string input;  ///< ... or by a new image, run through the store's config
    int64_t label = -1;  ///< label of `input` (−1: its only label)
    int32_t k = 10;
    std::string metric = "l2";
    bool json = false;
    bool quiet = false;
    bool approximate = false;  ///< search STORE.ivf (voxsphere index) instead of the matrix
    int32_t nprobe = 32;       ///< inverted lists probed by the approximate search
    bool mirror = false;       ///< aligned descriptors: reflections allowed (8 sign patterns)
    bool explain = false;      ///< per hit: the distance's parts (size, shape, low, high degrees)
    int32_t refine = 0;        ///< re-rank the `refine` nearest by the refined distance (0: off)
};
/// `voxsphere query STORE (--id ID | --input FILE [--label L]) -k K [--metric] [--json]
/// [--mirror] [--explain | --refine K]`: exact k nearest neighbours over the store's descriptor matrix (for
/// aligned descriptors the minimum over the sign patterns of the aligned frame).
int query_command(const QueryRequest& request);

/// `voxsphere index STORE [--nlist N]`: builds the approximate index STORE.ivf (FAISS IVF-Flat).
int index_command(const std::string& store, int32_t nlist, bool quiet);

struct StatsRequest {
    std::string store, group_by = "label", out_dir, format = "ply";
    int32_t level = -1;  ///< icosphere level of the mean reconstructions; −1: the store's
    bool json = false;
};
/// `voxsphere stats STORE --group-by label|source|method [--out-dir DIR]`: mean normalized
/// coefficients per group, the mean shapes' volume and area, and their reconstructions.
int stats_command(const StatsRequest& request);

struct ReportRequest {
    std::string store, out_dir;
    /// More stores of the same objects: the report adds a comparison section of `store` and
    /// these (apps/compare.h) with `store` as the baseline unless `baseline` names another.
    std::vector<std::string> compare;
    std::string baseline;
    std::vector<std::string> ids;  ///< empty: every object
    int32_t level = 4;             ///< icosphere level of the reconstructions shown
    bool initial_map = true;       ///< also draw the harmonic map when the stored map is not it
    bool view3d = true;            ///< the interactive 3D view (three.js), when three.js is there
    bool quiet = false;
};
/// `voxsphere report STORE [STORE...] --out DIR [--ids A,B]`: DIR/index.html with the run's
/// table and the pictures of every object of the first store (scripts/report.py, matplotlib),
/// and with several stores a comparison section (DIR/compare/, as `compare --out-dir` writes
/// it); prints the page's path.
int report_command(const ReportRequest& request);

/// Degrees of the reconstructions shown for an object fitted up to `fitted`: 5, 10, 20, or
/// fitted/4, fitted/2, fitted when it was fitted lower (distinct, ≥ 1).
[[nodiscard]] std::vector<int32_t> report_degrees(int32_t fitted);

/// A sphere map read from two mesh files, measured as the store measures its own.
struct MapEvaluation {
    int64_t vertices = 0, triangles = 0;
    bool reversed = false;              ///< the triangles were inward and were reversed
    double max_radius_deviation = 0.0;  ///< max | ‖u‖ − 1 | of the file's sphere points
    double volume = 0.0;                ///< of the surface
    engine::MapMetrics metrics;
    int32_t degree = 0;                 ///< of the SH fit
    engine::ReconstructionError error;  ///< of the fit at its degree (volume: vs the surface's)
};
/// Reads SURFACE and SPHERE (ply, obj or vtk with the same points in the same order; the
/// sphere's cells, if any, must be the surface's) and measures the map: flips, D_A, area
/// ratios, D_L, and the SH fit error at `degree` (−1: sh.degree's default).
/// \throws engine::IoError, engine::InvalidInput (mismatched meshes, a zero point),
///         engine::TopologyError (a surface that is not a closed genus-0 manifold).
[[nodiscard]] MapEvaluation evaluate_map(const std::string& surface_path,
                                         const std::string& sphere_path, int32_t degree);
/// `voxsphere evaluate SURFACE SPHERE [--degree L] [--json]`: prints evaluate_map's figures.
int evaluate_command(const std::string& surface_path, const std::string& sphere_path,
                     int32_t degree, bool json);

/// Prints the per-object metrics table of a store (used by demo and inspect).
void print_metrics_table(const std::string& store);

}  // namespace voxsphere::apps
