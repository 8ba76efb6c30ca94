#include "engine/config.h"

#include <cmath>
#include <functional>
#include <sstream>
#include <toml++/toml.h>
#include <variant>

#include "engine/errors.h"

namespace voxsphere::engine {

namespace {

using FieldRef = std::variant<int32_t*, int64_t*, double*, bool*, std::string*,
                              std::vector<int64_t>*>;

struct Field {
    const char* key;  // "section.name"
    FieldRef ref;
};

// The one list of configurable keys: loading, overrides and serialization all go through it.
std::vector<Field> fields(Config& c) {
    return {
        {"input.connectivity", &c.input.connectivity},
        {"input.binary", &c.input.binary},
        {"input.labels", &c.input.labels},
        {"input.max_voxels", &c.input.max_voxels},
        {"extract.largest_component", &c.extract.largest_component},
        {"extract.fill_cavities", &c.extract.fill_cavities},
        {"repair.mode", &c.repair.mode},
        {"repair.min_dice", &c.repair.min_dice},
        {"repair.max_changed_fraction", &c.repair.max_changed_fraction},
        {"repair.alternatives_above", &c.repair.alternatives_above},
        {"repair.single_voxel_moves", &c.repair.single_voxel_moves},
        {"surface.diagonal", &c.surface.diagonal},
        {"surface.max_vertices", &c.surface.max_vertices},
        {"param.method", &c.param.method},
        {"param.graph", &c.param.graph},
        {"param.solver", &c.param.solver},
        {"param.tolerance", &c.param.tolerance},
        {"param.max_iterations", &c.param.max_iterations},
        {"clusters.probability", &c.clusters.probability},
        {"clusters.min_size", &c.clusters.min_size},
        {"clusters.max_rounds", &c.clusters.max_rounds},
        {"clusters.fair_share", &c.clusters.fair_share},
        {"clusters.min_gain", &c.clusters.min_gain},
        {"clusters.patience", &c.clusters.patience},
        {"convex.min_depth", &c.convex.min_depth},
        {"convex.lateral_weight", &c.convex.lateral_weight},
        {"convex.tipward_weight", &c.convex.tipward_weight},
        {"convex.symmetry", &c.convex.symmetry},
        {"convex.min_decades", &c.convex.min_decades},
        {"convex.backoff_rounds", &c.convex.backoff_rounds},
        {"convex.reembed", &c.convex.reembed},
        {"relax.enabled", &c.relax.enabled},
        {"relax.trigger", &c.relax.trigger},
        {"relax.sweeps", &c.relax.sweeps},
        {"relax.below", &c.relax.below},
        {"relax.ceiling", &c.relax.ceiling},
        {"relax.min_gain", &c.relax.min_gain},
        {"relax.patience", &c.relax.patience},
        {"relax.joint_vertices", &c.relax.joint_vertices},
        {"relax.joint_rings", &c.relax.joint_rings},
        {"hierarchy.clusters", &c.hierarchy.clusters},
        {"hierarchy.base_vertices", &c.hierarchy.base_vertices},
        {"hierarchy.level_fraction", &c.hierarchy.level_fraction},
        {"hierarchy.max_degree", &c.hierarchy.max_degree},
        {"hierarchy.max_levels", &c.hierarchy.max_levels},
        {"hierarchy.level_objective", &c.hierarchy.level_objective},
        {"hierarchy.level_iterations", &c.hierarchy.level_iterations},
        {"hierarchy.level_target_area_distortion", &c.hierarchy.level_target_area_distortion},
        {"hierarchy.reembed_inserted", &c.hierarchy.reembed_inserted},
        {"hierarchy.final_objective", &c.hierarchy.final_objective},
        {"auto.cluster_ratio", &c.automatic.cluster_ratio},
        {"auto.area_bound", &c.automatic.area_bound},
        {"auto.starshaped", &c.automatic.starshaped},
        {"auto.finish_iterations", &c.automatic.finish_iterations},
        {"auto.retry_untangle_rounds", &c.automatic.retry_untangle_rounds},
        {"auto.retry_max_iterations", &c.automatic.retry_max_iterations},
        {"auto.time_budget", &c.automatic.time_budget},
        {"optimize.enabled", &c.optimize.enabled},
        {"optimize.objective", &c.optimize.objective},
        {"optimize.area_weight", &c.optimize.area_weight},
        {"optimize.length_weight", &c.optimize.length_weight},
        {"optimize.variables", &c.optimize.variables},
        {"optimize.solver", &c.optimize.solver},
        {"optimize.preconditioner", &c.optimize.preconditioner},
        {"optimize.flip_margin", &c.optimize.flip_margin},
        {"optimize.constraint_weight", &c.optimize.constraint_weight},
        {"optimize.lbfgs_rank", &c.optimize.lbfgs_rank},
        {"optimize.multigrid_vertices", &c.optimize.multigrid_vertices},
        {"optimize.restart_step_ratio", &c.optimize.restart_step_ratio},
        {"optimize.untangle_reembed", &c.optimize.untangle_reembed},
        {"optimize.equalize_latitude", &c.optimize.equalize_latitude},
        {"optimize.untangle_iterations", &c.optimize.untangle_iterations},
        {"optimize.untangle_rounds", &c.optimize.untangle_rounds},
        {"optimize.free_iterations", &c.optimize.free_iterations},
        {"optimize.free_after", &c.optimize.free_after},
        {"optimize.untangle_weight_growth", &c.optimize.untangle_weight_growth},
        {"optimize.untangle_weights", &c.optimize.untangle_weights},
        {"optimize.max_iterations", &c.optimize.max_iterations},
        {"optimize.relative_decrease", &c.optimize.relative_decrease},
        {"optimize.decrease_window", &c.optimize.decrease_window},
        {"optimize.converged_area_distortion", &c.optimize.converged_area_distortion},
        {"optimize.stall_relative_decrease", &c.optimize.stall_relative_decrease},
        {"optimize.gradient_tolerance", &c.optimize.gradient_tolerance},
        {"optimize.target_area_distortion", &c.optimize.target_area_distortion},
        {"optimize.area_bound", &c.optimize.area_bound},
        {"optimize.area_bound_iterations", &c.optimize.area_bound_iterations},
        {"kernel.seed", &c.kernel.seed},
        {"kernel.normal_radius", &c.kernel.normal_radius},
        {"kernel.tolerance", &c.kernel.tolerance},
        {"kernel.early_test", &c.kernel.early_test},
        {"kernel.patience", &c.kernel.patience},
        {"starshaped.resample", &c.starshaped.resample},
        {"starshaped.grid_points", &c.starshaped.grid_points},
        {"starshaped.repair_rounds", &c.starshaped.repair_rounds},
        {"sh.degree", &c.sh.degree},
        {"sh.error_degrees", &c.sh.error_degrees},
        {"sh.reconstruction_level", &c.sh.reconstruction_level},
        {"sh.regularization", &c.sh.regularization},
        {"descriptors.enabled", &c.descriptors.enabled},
        {"descriptors.degree", &c.descriptors.degree},
        {"descriptors.kind", &c.descriptors.kind},
        {"descriptors.scale", &c.descriptors.scale},
        {"descriptors.aligned_degree", &c.descriptors.aligned_degree},
        {"descriptors.shape_weight", &c.descriptors.shape_weight},
        {"run.threads", &c.run.threads},
        {"run.max_in_flight", &c.run.max_in_flight},
        {"run.progress", &c.run.progress},
        {"run.memory_limit_mib", &c.run.memory_limit_mib},
        {"run.fsync", &c.run.fsync},
        {"run.experiment", &c.run.experiment},
        {"run.variant", &c.run.variant},
    };
}

[[noreturn]] void fail(const std::string& where, const std::string& key, const std::string& why) {
    throw ConfigError(where + ": " + key + ": " + why);
}

int64_t as_integer(const toml::node& node, const std::string& where, const std::string& key) {
    if (auto v = node.value_exact<int64_t>()) return *v;
    fail(where, key, "expected an integer");
}

void assign(const Field& field, const toml::node& node, const std::string& where) {
    const std::string key = field.key;
    std::visit(
        [&](auto* target) {
            using T = std::remove_pointer_t<decltype(target)>;
            if constexpr (std::is_same_v<T, int32_t>) {
                const int64_t v = as_integer(node, where, key);
                if (v < INT32_MIN || v > INT32_MAX) fail(where, key, "out of range");
                *target = static_cast<int32_t>(v);
            } else if constexpr (std::is_same_v<T, int64_t>) {
                *target = as_integer(node, where, key);
            } else if constexpr (std::is_same_v<T, double>) {
                auto v = node.value<double>();  // integers are accepted too
                if (!v) fail(where, key, "expected a number");
                *target = *v;
            } else if constexpr (std::is_same_v<T, bool>) {
                auto v = node.value_exact<bool>();
                if (!v) fail(where, key, "expected true or false");
                *target = *v;
            } else if constexpr (std::is_same_v<T, std::string>) {
                auto v = node.value_exact<std::string>();
                if (!v) fail(where, key, "expected a string");
                *target = *v;
            } else {
                const auto* arr = node.as_array();
                if (arr == nullptr) fail(where, key, "expected an array of integers");
                target->clear();
                for (const auto& element : *arr) target->push_back(as_integer(element, where, key));
            }
        },
        field.ref);
}

const Field* find_field(const std::vector<Field>& list, const std::string& key) {
    for (const auto& f : list)
        if (key == f.key) return &f;
    return nullptr;
}

/// Keys that no longer exist, with why. A config file or `--set` naming one is an error that
/// says so; the config a store keeps (parse_config) may still hold them, and there they are
/// ignored, so that older stores stay readable.
struct RetiredKey {
    const char* key;
    const char* why;
};
constexpr const char* kNoRefinement =
    "Paper III's weights are no longer refined: the optimizer opens the clusters of the "
    "unrefined map (README \"The hard path\")";
constexpr const char* kNoResolveAfter =
    "Paper III's map no longer gets Paper II's T_v rounds: the optimizer opens its clusters "
    "(README \"The hard path\")";
constexpr RetiredKey kRetiredKeys[] = {
    {"convex.refine_cap", kNoRefinement},
    {"convex.refine_exponent", kNoRefinement},
    {"convex.refine_rounds", kNoRefinement},
    {"convex.refine_time_budget", kNoRefinement},
    {"convex.refine_trigger", kNoRefinement},
    {"convex.refine_vertices_below", kNoRefinement},
    {"convex.resolve_after", kNoResolveAfter},
    {"convex.resolve_min_gain", kNoResolveAfter},
    {"convex.resolve_patience", kNoResolveAfter},
    {"convex.resolve_probability", kNoResolveAfter},
    {"convex.resolve_trigger", kNoResolveAfter},
    {"hierarchy.time_budget",
     "every default limit counts work, not time: the hierarchy counts iterations "
     "(hierarchy.level_iterations); auto.time_budget is the opt-in time limit"},
    {"optimize.time_budget",
     "every default limit counts work, not time: the optimizer counts iterations "
     "(optimize.max_iterations); auto.time_budget is the opt-in time limit"},
};

const RetiredKey* find_retired(const std::string& key) {
    for (const auto& r : kRetiredKeys)
        if (key == r.key) return &r;
    return nullptr;
}

[[noreturn]] void fail_unknown(const std::string& where, const std::string& key) {
    if (const RetiredKey* r = find_retired(key)) fail(where, key, std::string("retired: ") + r->why);
    fail(where, key, "unknown key");
}

/// `stored`: the text is a store's own config (retired keys are skipped).
void apply_table(Config& config, const toml::table& table, const std::string& where,
                 bool stored) {
    const auto list = fields(config);
    for (const auto& [section, node] : table) {
        const auto* sub = node.as_table();
        const std::string section_name(section.str());
        if (sub == nullptr) fail(where, section_name, "expected a [section]");
        for (const auto& [name, value] : *sub) {
            const std::string key = section_name + "." + std::string(name.str());
            const Field* f = find_field(list, key);
            if (f == nullptr && stored && find_retired(key) != nullptr) continue;
            if (f == nullptr) fail_unknown(where, key);
            assign(*f, value, where);
        }
    }
}

}  // namespace

Config load_config(const std::string& path) {
    Config config;
    toml::table table;
    try {
        table = toml::parse_file(path);
    } catch (const toml::parse_error& e) {
        std::ostringstream msg;
        msg << path << ": " << e.description() << " (line " << e.source().begin.line << ")";
        throw ConfigError(msg.str());
    }
    apply_table(config, table, path, /*stored=*/false);
    validate(config);
    return config;
}

Config parse_config(const std::string& toml_text, const std::string& where) {
    Config config;
    toml::table table;
    try {
        table = toml::parse(toml_text);
    } catch (const toml::parse_error& e) {
        std::ostringstream msg;
        msg << where << ": " << e.description() << " (line " << e.source().begin.line << ")";
        throw ConfigError(msg.str());
    }
    apply_table(config, table, where, /*stored=*/true);
    validate(config);
    return config;
}

void apply_override(Config& config, const std::string& assignment) {
    const auto eq = assignment.find('=');
    const std::string where = "--set " + assignment;
    if (eq == std::string::npos || eq == 0) throw ConfigError(where + ": expected key=value");
    const std::string key = assignment.substr(0, eq);
    std::string value = assignment.substr(eq + 1);
    if (!is_config_key(key)) {
        if (find_retired(key) != nullptr) fail_unknown(where, key);
        throw ConfigError(where + ": unknown key '" + key + "'");
    }
    try {
        static_cast<void>(toml::parse("v = " + value));
    } catch (const toml::parse_error&) {
        // A bare word is a string: --set param.method=harmonic
        try {
            static_cast<void>(toml::parse("v = \"" + value + "\""));
            value = "\"" + value + "\"";
        } catch (const toml::parse_error& e) {
            throw ConfigError(where + ": cannot parse value (" + std::string(e.description()) +
                              ")");
        }
    }
    apply_setting(config, key, value, where);
}

bool is_config_key(const std::string& key) {
    Config probe;
    return find_field(fields(probe), key) != nullptr;
}

void apply_setting(Config& config, const std::string& key, const std::string& value,
                   const std::string& where) {
    Config updated = config;  // a rejected setting leaves the config as it was
    const auto list = fields(updated);
    const Field* f = find_field(list, key);
    if (f == nullptr) fail_unknown(where, key);
    toml::table parsed;
    try {
        parsed = toml::parse("v = " + value);
    } catch (const toml::parse_error& e) {
        fail(where, key, "cannot parse value (" + std::string(e.description()) + ")");
    }
    assign(*f, *parsed.get("v"), where);
    validate(updated);
    config = std::move(updated);
}

void validate(const Config& c) {
    auto bad = [](const std::string& key, const std::string& why) {
        throw ConfigError("config: " + key + ": " + why);
    };
    if (c.input.connectivity != 6 && c.input.connectivity != 26)
        bad("input.connectivity", "must be 6 or 26");
    if (c.input.max_voxels <= 0) bad("input.max_voxels", "must be positive");
    {  // repair (issue #9)
        const auto& m = c.repair.mode;
        if (m != "off" && m != "fill" && m != "cut" && m != "minimal")
            bad("repair.mode", "must be off, fill, cut or minimal");
        if (!(c.repair.max_changed_fraction >= 0.0 && c.repair.max_changed_fraction <= 1.0))
            bad("repair.max_changed_fraction", "must be in [0, 1]");
        if (!(c.repair.min_dice >= 0.0 && c.repair.min_dice <= 1.0))
            bad("repair.min_dice", "must be in [0, 1]");
        if (!(c.repair.alternatives_above >= 0.0 && c.repair.alternatives_above <= 1.0))
            bad("repair.alternatives_above", "must be in [0, 1]");
    }
    if (c.surface.diagonal != "alternate" && c.surface.diagonal != "parallel")
        bad("surface.diagonal", "must be parallel or alternate");
    if (c.surface.max_vertices <= 0) bad("surface.max_vertices", "must be positive");
    const std::string& m = c.param.method;
    if (m != "auto" && m != "harmonic" && m != "cluster_resolve" && m != "convex" &&
        m != "hierarchy" && m != "starshaped")
        bad("param.method", "unknown method '" + m +
                                "' (auto, harmonic, cluster_resolve, convex, hierarchy, starshaped)");
    const auto& h = c.hierarchy;
    if (h.base_vertices < 8) bad("hierarchy.base_vertices", "must be >= 8");
    if (!(h.level_fraction > 0.0 && h.level_fraction <= 1.0))
        bad("hierarchy.level_fraction", "must be in (0, 1]");
    if (h.max_degree < 3) bad("hierarchy.max_degree", "must be >= 3");
    if (h.max_levels < 0) bad("hierarchy.max_levels", "must be >= 0");
    for (const auto* obj : {&h.level_objective, &h.final_objective})
        if (*obj != "area" && *obj != "isometric" && *obj != "combined")
            bad(obj == &h.level_objective ? "hierarchy.level_objective"
                                          : "hierarchy.final_objective",
                "must be area, isometric or combined");
    if (h.level_iterations < 0) bad("hierarchy.level_iterations", "must be >= 0");
    if (!(h.level_target_area_distortion >= 0.0))
        bad("hierarchy.level_target_area_distortion", "must be >= 0");
    if (!(c.automatic.cluster_ratio >= 0.0 && c.automatic.cluster_ratio < 1.0))
        bad("auto.cluster_ratio", "must be in [0, 1)");
    if (!(c.automatic.area_bound > 0.0)) bad("auto.area_bound", "must be positive");
    if (c.automatic.finish_iterations < 0) bad("auto.finish_iterations", "must be >= 0");
    if (c.automatic.retry_untangle_rounds < 0) bad("auto.retry_untangle_rounds", "must be >= 0");
    if (c.automatic.retry_max_iterations < 0) bad("auto.retry_max_iterations", "must be >= 0");
    if (!(c.automatic.time_budget >= 0.0 && c.automatic.time_budget <= 1e9))
        bad("auto.time_budget", "must be in [0, 1e9] seconds");
    const auto& cl = c.clusters;
    if (!(cl.probability > 0.0 && cl.probability < 1.0))
        bad("clusters.probability", "must be in (0, 1)");
    if (cl.min_size < 1) bad("clusters.min_size", "must be >= 1");
    if (cl.max_rounds < 0) bad("clusters.max_rounds", "must be >= 0");
    if (!(cl.fair_share > 0.0)) bad("clusters.fair_share", "must be positive");
    if (!(cl.min_gain >= 1.0)) bad("clusters.min_gain", "must be >= 1");
    if (cl.patience < 1) bad("clusters.patience", "must be >= 1");
    if (c.convex.min_depth < 1) bad("convex.min_depth", "must be >= 1");
    if (!(c.convex.lateral_weight > 0.0 && c.convex.lateral_weight <= 1.0))
        bad("convex.lateral_weight", "must be in (0, 1]");
    if (!(c.convex.tipward_weight > 0.0 && c.convex.tipward_weight <= 1.0))
        bad("convex.tipward_weight", "must be in (0, 1]");
    if (!(c.convex.min_decades >= 0.0)) bad("convex.min_decades", "must be >= 0");
    if (c.convex.backoff_rounds < 0) bad("convex.backoff_rounds", "must be >= 0");
    if (!(c.relax.trigger >= 0.0 && c.relax.trigger <= 1.0))
        bad("relax.trigger", "must be in [0, 1]");
    if (c.relax.sweeps < 0) bad("relax.sweeps", "must be >= 0");
    if (!(c.relax.below >= 1.0 && c.relax.below <= 1e12))
        bad("relax.below", "must be in [1, 1e12]");
    if (!(c.relax.ceiling > 0.0 && c.relax.ceiling <= 1e12))
        bad("relax.ceiling", "must be in (0, 1e12]");
    if (!(c.relax.min_gain >= 1.0)) bad("relax.min_gain", "must be >= 1");
    if (c.relax.patience < 1) bad("relax.patience", "must be >= 1");
    if (c.relax.joint_vertices < 0 || c.relax.joint_vertices > 1000)
        bad("relax.joint_vertices", "must be in [0, 1000]");
    if (c.relax.joint_rings < 0 || c.relax.joint_rings > 10)
        bad("relax.joint_rings", "must be in [0, 10]");
    if (c.param.graph != "triangles" && c.param.graph != "quads")
        bad("param.graph", "must be triangles or quads");
    if (c.param.solver != "auto" && c.param.solver != "cholesky" && c.param.solver != "cholmod" &&
        c.param.solver != "cg")
        bad("param.solver", "must be auto, cholesky, cholmod or cg");
    if (!(c.param.tolerance > 0.0 && c.param.tolerance < 1.0))
        bad("param.tolerance", "must be in (0, 1)");
    if (c.param.max_iterations <= 0) bad("param.max_iterations", "must be positive");
    const auto& o = c.optimize;
    if (o.objective != "area" && o.objective != "isometric" && o.objective != "combined")
        bad("optimize.objective", "must be area, isometric or combined");
    if (o.variables != "tangent" && o.variables != "spherical")
        bad("optimize.variables", "must be tangent or spherical");
    if (o.solver != "lbfgs" && o.solver != "gauss_newton" && o.solver != "auto")
        bad("optimize.solver", "must be auto, lbfgs or gauss_newton");
    if (o.solver == "gauss_newton" && o.variables != "tangent")
        bad("optimize.solver", "gauss_newton needs optimize.variables = tangent");
    if (!(o.area_weight >= 0.0) || !(o.length_weight >= 0.0) ||
        (o.objective == "combined" && !(o.area_weight + o.length_weight > 0.0)))
        bad("optimize.area_weight", "weights must be >= 0 and not both 0");
    if (!(o.flip_margin > 0.0 && o.flip_margin < 1.0)) bad("optimize.flip_margin", "must be in (0, 1)");
    if (!(o.constraint_weight > 0.0)) bad("optimize.constraint_weight", "must be positive");
    if (o.lbfgs_rank < 1 || o.lbfgs_rank > 100) bad("optimize.lbfgs_rank", "must be in [1, 100]");
    if (o.multigrid_vertices < 1) bad("optimize.multigrid_vertices", "must be >= 1");
    if (!(o.restart_step_ratio >= 0.0 && o.restart_step_ratio < 1.0))
        bad("optimize.restart_step_ratio", "must be in [0, 1)");
    if (o.untangle_iterations < 1) bad("optimize.untangle_iterations", "must be >= 1");
    if (o.untangle_rounds < 0) bad("optimize.untangle_rounds", "must be >= 0");
    if (o.free_iterations < 0) bad("optimize.free_iterations", "must be >= 0");
    if (o.free_after < 1) bad("optimize.free_after", "must be >= 1");
    if (!(o.untangle_weight_growth >= 1.0 && o.untangle_weight_growth <= 1e6))
        bad("optimize.untangle_weight_growth", "must be in [1, 1e6]");
    if (o.untangle_weights != "mean_value" && o.untangle_weights != "uniform")
        bad("optimize.untangle_weights", "must be mean_value or uniform");
    if (o.max_iterations < 0) bad("optimize.max_iterations", "must be >= 0");
    if (!(o.relative_decrease >= 0.0 && o.relative_decrease < 1.0))
        bad("optimize.relative_decrease", "must be in [0, 1)");
    if (o.decrease_window < 1 || o.decrease_window > 1000)
        bad("optimize.decrease_window", "must be in [1, 1000]");
    if (!(o.converged_area_distortion >= 0.0))
        bad("optimize.converged_area_distortion", "must be >= 0");
    if (!(o.stall_relative_decrease >= 0.0 && o.stall_relative_decrease < 1.0))
        bad("optimize.stall_relative_decrease", "must be in [0, 1)");
    if (!(o.gradient_tolerance >= 0.0)) bad("optimize.gradient_tolerance", "must be >= 0");
    if (!(o.target_area_distortion >= 0.0))
        bad("optimize.target_area_distortion", "must be >= 0");
    if (!(o.area_bound >= 0.0)) bad("optimize.area_bound", "must be >= 0");
    if (o.area_bound_iterations < 0) bad("optimize.area_bound_iterations", "must be >= 0");
    if (c.kernel.seed < 0) bad("kernel.seed", "must be >= 0");
    if (c.kernel.normal_radius < 1 || c.kernel.normal_radius > 10)
        bad("kernel.normal_radius", "must be in [1, 10]");
    if (!(c.kernel.tolerance >= 0.0 && c.kernel.tolerance <= 2.0))
        bad("kernel.tolerance", "must be in [0, 2] (voxels)");
    if (c.kernel.patience < 0) bad("kernel.patience", "must be >= 0 (0: apply every half-space)");
    const auto& r = c.starshaped.resample;
    if (r != "none" && r != "sparse" && r != "sphere")
        bad("starshaped.resample", "must be none, sparse or sphere");
    if (c.starshaped.grid_points < 0 || c.starshaped.grid_points > 10'000'000)
        bad("starshaped.grid_points", "must be in [0, 10000000] (0: 10 x (sh.degree + 1)^2)");
    if (c.starshaped.repair_rounds < 0 || c.starshaped.repair_rounds > 1000)
        bad("starshaped.repair_rounds", "must be in [0, 1000] (0: off)");
    if (c.sh.degree < 0 || c.sh.degree > 100) bad("sh.degree", "must be in [0, 100]");
    // A degree above the fitted one is skipped (as for a small object, fitted below sh.degree),
    // so that `--set sh.degree=12` alone is a valid config.
    for (int64_t d : c.sh.error_degrees)
        if (d < 0 || d > 100)
            bad("sh.error_degrees", "degree " + std::to_string(d) + " outside [0, 100]");
    if (c.sh.reconstruction_level < 0 || c.sh.reconstruction_level > 8)
        bad("sh.reconstruction_level", "must be in [0, 8]");
    if (!(c.sh.regularization >= 0.0 && c.sh.regularization <= 1.0))
        bad("sh.regularization", "must be in [0, 1]");
    const auto& d = c.descriptors;
    if (d.degree < 1 || d.degree > 100) bad("descriptors.degree", "must be in [1, 100]");
    if (d.kind != "aligned" && d.kind != "normalized_energies" && d.kind != "singular_values" &&
        d.kind != "energies")
        bad("descriptors.kind", "must be aligned, normalized_energies, singular_values or energies");
    if (d.aligned_degree < 1 || d.aligned_degree > 20)
        bad("descriptors.aligned_degree", "must be in [1, 20]");
    if (!(d.shape_weight >= 0.0 && d.shape_weight <= 100.0))
        bad("descriptors.shape_weight", "must be in [0, 100]");
    if (d.scale != "none" && d.scale != "area" && d.scale != "ellipsoid")
        bad("descriptors.scale", "must be none, area or ellipsoid");
    if (c.run.threads < 0) bad("run.threads", "must be >= 0");
    if (c.run.max_in_flight < 0) bad("run.max_in_flight", "must be >= 0");
    if (c.run.memory_limit_mib < 0) bad("run.memory_limit_mib", "must be >= 0");
}

std::string to_toml(const Config& config) {
    Config copy = config;
    toml::table root;
    for (const auto& f : fields(copy)) {
        const std::string key = f.key;
        const auto dot = key.find('.');
        const std::string section = key.substr(0, dot), name = key.substr(dot + 1);
        if (!root.contains(section)) root.insert(section, toml::table{});
        auto* sub = root.get_as<toml::table>(section);
        std::visit(
            [&](auto* v) {
                using T = std::remove_pointer_t<decltype(v)>;
                if constexpr (std::is_same_v<T, std::vector<int64_t>>) {
                    toml::array arr;
                    for (int64_t x : *v) arr.push_back(x);
                    sub->insert(name, std::move(arr));
                } else if constexpr (std::is_same_v<T, int32_t>) {
                    sub->insert(name, static_cast<int64_t>(*v));
                } else {
                    sub->insert(name, *v);
                }
            },
            f.ref);
    }
    std::ostringstream out;
    out << root;
    return out.str();
}

}  // namespace voxsphere::engine
