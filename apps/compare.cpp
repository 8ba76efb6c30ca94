// `voxsphere compare STORE...`: the stores' metrics side by side (apps/compare.h).
#include "apps/compare.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <regex>
#include <set>

#include "apps/commands.h"
#include "apps/python_script.h"
#include "apps/row_json.h"
#include "engine/errors.h"
#include "io/run_store.h"
#include "io/store.h"

namespace voxsphere::apps {

namespace fs = std::filesystem;

namespace {

/// The `inspect --json` rows of a store, in index order.
std::vector<nlohmann::json> store_rows(const std::string& path) {
    const io::StoreReader store(path);
    if (const auto parts = io::pending_parts(path, store.generation()); !parts.empty())
        std::fprintf(stderr,
                     "voxsphere: %s: %zu more objects are committed but not merged yet (run the "
                     "same command again, or voxsphere compact %s): they are not compared\n",
                     path.c_str(), parts.size(), path.c_str());
    std::vector<nlohmann::json> rows;
    for (const auto& r : store.index())
        rows.push_back(row_json(r, store.read_object(r.id, /*with_arrays=*/false).timings));
    return rows;
}

/// q-quantile of sorted values, linear between order statistics.
double quantile(const std::vector<double>& sorted, double q) {
    const double pos = q * static_cast<double>(sorted.size() - 1);
    const auto lo = static_cast<size_t>(std::floor(pos));
    const size_t hi = std::min(lo + 1, sorted.size() - 1);
    return sorted[lo] + (pos - static_cast<double>(lo)) * (sorted[hi] - sorted[lo]);
}

MetricStats stats_of(std::vector<double> v) {
    MetricStats s;
    s.count = static_cast<int64_t>(v.size());
    if (v.empty()) {
        s.median = s.p90 = s.max = engine::kNaN;
        return s;
    }
    std::sort(v.begin(), v.end());
    s.median = quantile(v, 0.5);
    s.p90 = quantile(v, 0.9);
    s.max = v.back();
    return s;
}

bool number_of(const nlohmann::json& row, const std::string& metric, double& out) {
    const auto it = row.find(metric);
    if (it == row.end() || !it->is_number()) return false;
    out = it->get<double>();
    return std::isfinite(out);
}

std::string file_name(const std::string& path) {
    std::string n = fs::path(path).filename().string();
    if (n.size() > 3 && n.substr(n.size() - 3) == ".h5") n.resize(n.size() - 3);
    return n;
}

PairedMetric pair(const std::map<std::string, double>& base,
                  const std::map<std::string, double>& mine, bool higher_better) {
    PairedMetric p;
    std::vector<Change> changes;
    for (const auto& [id, b] : base) {
        const auto it = mine.find(id);
        if (it == mine.end()) continue;
        const double v = it->second;
        if (std::abs(v - b) <= kTieTolerance * std::max(std::abs(v), std::abs(b))) {
            ++p.ties;
            continue;
        }
        ++((v < b) != higher_better ? p.wins : p.losses);
        changes.push_back({id, b, v});
    }
    std::stable_sort(changes.begin(), changes.end(), [](const Change& x, const Change& y) {
        return std::abs(x.value - x.baseline) > std::abs(y.value - y.baseline);
    });
    if (changes.size() > 5) changes.resize(5);
    p.most_changed = std::move(changes);
    return p;
}

std::string fmt(double v) {
    if (!std::isfinite(v)) return "-";
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.4g", v);
    return buf;
}

void print_table(const Comparison& c) {
    int w = 24;  // the store column: as wide as the longest name
    for (const auto& s : c.stores) w = std::max(w, static_cast<int>(s.name.size()));
    std::printf("%-*s %8s %6s %6s %6s %6s\n", w, "store", "objects", "done", "failed",
                "+fail", "+done");
    for (const auto& s : c.stores)
        std::printf("%-*s %8lld %6lld %6lld %6lld %6lld%s\n", w, s.name.c_str(),
                    static_cast<long long>(s.objects), static_cast<long long>(s.done),
                    static_cast<long long>(s.failed), static_cast<long long>(s.newly_failed),
                    static_cast<long long>(s.newly_done),
                    s.name == c.baseline ? "  (baseline)" : "");
    for (const auto& m : c.metrics) {
        std::printf("\n%s (%s is better; wins/losses/ties against %s)\n", m.c_str(),
                    higher_is_better(m) ? "higher" : "lower", c.baseline.c_str());
        std::printf("  %-*s %5s %11s %11s %11s %5s %5s %5s\n", w, "store", "n", "median", "p90",
                    "max", "wins", "loss", "ties");
        for (const auto& s : c.stores) {
            const auto& st = s.stats.at(m);
            std::printf("  %-*s %5lld %11s %11s %11s", w, s.name.c_str(),
                        static_cast<long long>(st.count), fmt(st.median).c_str(),
                        fmt(st.p90).c_str(), fmt(st.max).c_str());
            const auto it = s.paired.find(m);
            if (it == s.paired.end()) {
                std::printf("\n");
                continue;
            }
            const auto& p = it->second;
            std::printf(" %5lld %5lld %5lld\n", static_cast<long long>(p.wins),
                        static_cast<long long>(p.losses), static_cast<long long>(p.ties));
            if (p.most_changed.empty()) continue;
            std::printf("    most changed:");
            for (size_t k = 0; k < std::min<size_t>(3, p.most_changed.size()); ++k) {
                const auto& ch = p.most_changed[k];
                std::printf("%s %s %s -> %s", k ? "," : "", ch.id.c_str(),
                            fmt(ch.baseline).c_str(), fmt(ch.value).c_str());
            }
            std::printf("\n");
        }
    }
}

void write_text(const fs::path& path, const std::string& text) {
    std::ofstream f(path);
    f << text;
    f.close();
    if (!f) throw engine::IoError(path.string() + ": write failed");
}

std::string tsv_number(double v) {
    if (!std::isfinite(v)) return "";
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.17g", v);
    return buf;
}

/// One TSV row of `cells` onto `out`.
void append_row(std::string& out, const std::vector<std::string>& cells) {
    for (size_t k = 0; k < cells.size(); ++k) {
        out.append(cells[k]);
        out.push_back(k + 1 < cells.size() ? '\t' : '\n');
    }
}

}  // namespace

bool higher_is_better(const std::string& metric) {
    return metric == "area_ratio_min" || metric == "repair_dice";
}

std::vector<std::string> default_metrics(const std::vector<std::vector<nlohmann::json>>& rows) {
    std::set<int> degrees;
    static const std::regex rms("reconstruction_rms_voxels_L([0-9]+)");
    for (const auto& store : rows)
        for (const auto& row : store)
            for (const auto& [key, value] : row.items()) {
                std::smatch m;
                if (std::regex_match(key, m, rms)) degrees.insert(std::stoi(m[1].str()));
            }
    // The figures format 10 added, when a store has them (a version-9 store has not).
    const auto present = [&](const std::string& key) {
        for (const auto& store : rows)
            for (const auto& row : store)
                if (const auto it = row.find(key); it != row.end() && it->is_number()) return true;
        return false;
    };
    std::vector<std::string> metrics{"flips", "area_distortion", "length_distortion"};
    if (present("stretch_l2")) metrics.emplace_back("stretch_l2");
    for (const int d : degrees) metrics.push_back("reconstruction_rms_voxels_L" + std::to_string(d));
    if (!degrees.empty()) {
        const std::string held = "heldback_rms_voxels_L" + std::to_string(*degrees.rbegin());
        if (present(held)) metrics.push_back(held);
    }
    metrics.emplace_back("seconds");
    metrics.emplace_back("optimize_iterations");
    return metrics;
}

Comparison compare_stores(const std::vector<std::string>& paths, const std::string& baseline,
                          std::vector<std::string> metrics) {
    if (paths.empty()) throw engine::InvalidInput("compare: no stores");
    std::vector<std::vector<nlohmann::json>> rows;
    for (const auto& p : paths) rows.push_back(store_rows(p));
    Comparison c;
    c.metrics = metrics.empty() ? default_metrics(rows) : std::move(metrics);
    std::map<std::string, int> name_count;
    for (const auto& p : paths) ++name_count[file_name(p)];
    for (size_t i = 0; i < paths.size(); ++i) {
        StoreComparison s;
        s.path = paths[i];
        s.name = name_count[file_name(paths[i])] > 1 ? paths[i] : file_name(paths[i]);
        for (const auto& row : rows[i]) {
            ++s.objects;
            if (row.value("status", "") != "done") {
                ++s.failed;
                continue;
            }
            ++s.done;
            for (const auto& m : c.metrics)
                if (double v = 0; number_of(row, m, v)) s.values[m][row["id"].get<std::string>()] = v;
        }
        for (const auto& m : c.metrics) {
            std::vector<double> v;
            for (const auto& [id, x] : s.values[m]) v.push_back(x);
            s.stats[m] = stats_of(std::move(v));
        }
        c.stores.push_back(std::move(s));
    }
    for (const auto& m : c.metrics) {
        bool any = false;
        for (const auto& s : c.stores) any = any || s.stats.at(m).count > 0;
        if (!any)
            throw engine::InvalidInput("compare: metric '" + m +
                                       "': no done object has it as a number (the names are "
                                       "those of voxsphere inspect --json)");
    }
    size_t base = 0;
    if (!baseline.empty()) {
        base = c.stores.size();
        for (size_t i = 0; i < c.stores.size(); ++i)
            if (c.stores[i].name == baseline || c.stores[i].path == baseline) base = i;
        if (base == c.stores.size()) {
            std::string names;
            for (const auto& s : c.stores) names += (names.empty() ? "" : ", ") + s.name;
            throw engine::InvalidInput("compare: --baseline " + baseline + ": no such store (" +
                                       names + ")");
        }
    }
    c.baseline = c.stores[base].name;
    std::map<std::string, std::string> base_status;
    for (const auto& row : rows[base]) base_status[row["id"]] = row.value("status", "");
    for (size_t i = 0; i < c.stores.size(); ++i) {
        if (i == base) continue;
        auto& s = c.stores[i];
        for (const auto& row : rows[i]) {
            const auto it = base_status.find(row["id"].get<std::string>());
            if (it == base_status.end()) continue;
            const bool done = row.value("status", "") == "done", was = it->second == "done";
            if (was && !done) ++s.newly_failed;
            if (!was && done) ++s.newly_done;
        }
        for (const auto& m : c.metrics)
            s.paired[m] = pair(c.stores[base].values[m], s.values[m], higher_is_better(m));
    }
    return c;
}

nlohmann::json comparison_json(const Comparison& c, bool values) {
    nlohmann::json j;
    j["baseline"] = c.baseline;
    j["metrics"] = c.metrics;
    nlohmann::json better = nlohmann::json::object();
    for (const auto& m : c.metrics) better[m] = higher_is_better(m) ? "higher" : "lower";
    j["better"] = better;
    j["stores"] = nlohmann::json::array();
    for (const auto& s : c.stores) {
        nlohmann::json o = {{"name", s.name},       {"path", s.path},
                            {"objects", s.objects}, {"done", s.done},
                            {"failed", s.failed},   {"newly_failed", s.newly_failed},
                            {"newly_done", s.newly_done}};
        nlohmann::json stats = nlohmann::json::object();
        for (const auto& [m, st] : s.stats)
            stats[m] = {{"count", st.count},
                        {"median", json_number(st.median)},
                        {"p90", json_number(st.p90)},
                        {"max", json_number(st.max)}};
        o["stats"] = stats;
        nlohmann::json paired = nlohmann::json::object();
        for (const auto& [m, p] : s.paired) {
            nlohmann::json changed = nlohmann::json::array();
            for (const auto& ch : p.most_changed)
                changed.push_back({{"id", ch.id}, {"baseline", ch.baseline}, {"value", ch.value}});
            paired[m] = {{"wins", p.wins},
                         {"losses", p.losses},
                         {"ties", p.ties},
                         {"most_changed", changed}};
        }
        o["paired"] = paired;
        if (values) o["values"] = s.values;
        j["stores"].push_back(std::move(o));
    }
    return j;
}

bool write_comparison(const Comparison& c, const std::string& dir) {
    const fs::path out(dir);
    std::error_code ec;
    fs::create_directories(out, ec);
    if (ec) throw engine::IoError(dir + ": cannot create folder (" + ec.message() + ")");
    std::string table =
        "store\tpath\tmetric\tbetter\tobjects\tdone\tfailed\tcount\tmedian\tp90\tmax\twins\t"
        "losses\tties\n";
    std::string paired = "store\tbaseline\tmetric\tid\tbaseline_value\tvalue\tchange\n";
    for (const auto& s : c.stores)
        for (const auto& m : c.metrics) {
            const auto& st = s.stats.at(m);
            const auto it = s.paired.find(m);
            const bool paired_here = it != s.paired.end();
            const std::vector<std::string> cells{
                s.name, s.path, m, higher_is_better(m) ? "higher" : "lower",
                std::to_string(s.objects), std::to_string(s.done), std::to_string(s.failed),
                std::to_string(st.count), tsv_number(st.median), tsv_number(st.p90),
                tsv_number(st.max), paired_here ? std::to_string(it->second.wins) : "",
                paired_here ? std::to_string(it->second.losses) : "",
                paired_here ? std::to_string(it->second.ties) : ""};
            append_row(table, cells);
            if (it == s.paired.end()) continue;
            const auto& base = std::find_if(c.stores.begin(), c.stores.end(), [&](const auto& b) {
                                   return b.name == c.baseline;
                               })->values.at(m);
            const auto mine = s.values.find(m);
            if (mine == s.values.end()) continue;
            for (const auto& [id, v] : mine->second) {
                const auto b = base.find(id);
                if (b == base.end()) continue;
                append_row(paired, {s.name, c.baseline, m, id, tsv_number(b->second),
                                    tsv_number(v), tsv_number(v - b->second)});
            }
        }
    write_text(out / "compare.tsv", table);
    write_text(out / "paired.tsv", paired);
    const fs::path json = out / "compare.json";
    write_text(json, comparison_json(c, /*values=*/true).dump(1) + "\n");
    return run_script("compare.py", json.string(), "compare");
}

int compare_command(const CompareRequest& request) {
    try {
        const Comparison c = compare_stores(request.stores, request.baseline, request.metrics);
        if (request.json) std::printf("%s\n", comparison_json(c, false).dump().c_str());
        else print_table(c);
        if (!request.out_dir.empty()) {
            std::fflush(stdout);
            if (!write_comparison(c, request.out_dir)) return kExitError;
            if (!request.quiet)
                std::fprintf(stderr, "voxsphere: compare: %s/compare.tsv, paired.tsv and the "
                                     "pictures\n",
                             request.out_dir.c_str());
        }
    } catch (const std::exception& e) {
        std::fprintf(stderr, "voxsphere: %s\n", e.what());
        return kExitError;
    }
    return kExitOk;
}

}  // namespace voxsphere::apps
