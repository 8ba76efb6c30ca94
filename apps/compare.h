#pragma once
/// Comparison of stores of the same objects (an experiment's variants, docs/experiments.md):
/// per store the done and failed counts and the median, p90 and max of each metric; per object,
/// paired against a baseline store, wins, losses and ties and the objects that changed most.
/// The figures are those of `inspect --json` (apps/row_json.h), under the same names.
#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace voxsphere::apps {

/// Median, 90th percentile and maximum of the finite values of one metric over the done
/// objects of a store. Percentiles interpolate linearly between order statistics (position
/// q·(n−1), numpy's default); the median of an even count is the mean of the middle two.
struct MetricStats {
    int64_t count = 0;
    double median = 0.0, p90 = 0.0, max = 0.0;
};

/// One object's change of a metric against the baseline.
struct Change {
    std::string id;
    double baseline = 0.0, value = 0.0;
};

/// Values within this relative difference are ties (rounding of otherwise equal results).
inline constexpr double kTieTolerance = 1e-9;

/// A metric of one store paired with the baseline over the objects done in both.
struct PairedMetric {
    int64_t wins = 0, losses = 0, ties = 0;  ///< better, worse, equal than the baseline
    std::vector<Change> most_changed;        ///< largest |value − baseline| first (up to 5)
};

struct StoreComparison {
    std::string name;  ///< the file name without .h5 (a variant's name), or the path if ambiguous
    std::string path;
    int64_t objects = 0, done = 0, failed = 0;
    /// Objects done in the baseline and failed here, and the other way round.
    int64_t newly_failed = 0, newly_done = 0;
    std::map<std::string, MetricStats> stats;    ///< by metric
    std::map<std::string, PairedMetric> paired;  ///< by metric (empty for the baseline)
    /// The done objects' values by metric and id (non-finite values left out).
    std::map<std::string, std::map<std::string, double>> values;
};

struct Comparison {
    std::string baseline;              ///< its name
    std::vector<std::string> metrics;  ///< in order
    std::vector<StoreComparison> stores;
};

/// The default metrics of the stores' rows: flips, area_distortion, length_distortion,
/// stretch_l2 (when a row has it), reconstruction_rms_voxels_L<d> for every error degree present,
/// heldback_rms_voxels_L<d> at the highest (when a row has it), seconds, optimize_iterations.
[[nodiscard]] std::vector<std::string> default_metrics(
    const std::vector<std::vector<nlohmann::json>>& rows);

/// True for metrics where a higher value is better (area_ratio_min, repair_dice); lower is
/// better for every other.
[[nodiscard]] bool higher_is_better(const std::string& metric);

/// Reads the stores (their `inspect --json` rows) and compares them. `baseline`: a store's name
/// or path ("" = the first); `metrics`: empty = default_metrics.
/// \throws engine::IoError (unreadable store), engine::InvalidInput (unknown baseline, a metric
/// that no done object of any store has as a number).
[[nodiscard]] Comparison compare_stores(const std::vector<std::string>& paths,
                                        const std::string& baseline,
                                        std::vector<std::string> metrics);

/// The comparison as JSON (`compare --json`; with `values`, also every object's values, as
/// compare.json carries them for the pictures).
[[nodiscard]] nlohmann::json comparison_json(const Comparison& c, bool values);

/// Writes DIR/compare.tsv (a row per store and metric), DIR/paired.tsv (a row per store,
/// metric and object done in both), DIR/compare.json and the pictures (scripts/compare.py:
/// DIR/box_<metric>.png, DIR/scatter_area_distortion_rms.png). Returns false if the pictures
/// could not be drawn (said on stderr; the tables are written).
/// \throws engine::IoError if a file cannot be written.
bool write_comparison(const Comparison& c, const std::string& dir);

}  // namespace voxsphere::apps
