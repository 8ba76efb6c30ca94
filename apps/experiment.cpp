#include "apps/experiment.h"

#include <glob.h>

#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>
#include <toml++/toml.h>

#include "engine/errors.h"

namespace voxsphere::apps {

namespace fs = std::filesystem;

namespace {

using Settings = std::vector<std::pair<std::string, std::string>>;

/// A TOML value as TOML text (what engine::apply_setting parses back).
std::string toml_text(const toml::node& node) {
    if (const auto* s = node.as_string()) {
        std::string out = "\"";
        for (const char c : s->get()) {
            if (c == '"' || c == '\\') out += '\\';
            if (c == '\n') {
                out += "\\n";
                continue;
            }
            out += c;
        }
        return out + "\"";
    }
    if (const auto* i = node.as_integer()) return std::to_string(i->get());
    if (const auto* d = node.as_floating_point()) {
        char buf[64];
        std::snprintf(buf, sizeof buf, "%.17g", d->get());
        std::string t = buf;
        // The shortest text that reads back as the same double.
        for (int p = 1; p <= 17; ++p) {
            std::snprintf(buf, sizeof buf, "%.*g", p, d->get());
            if (std::strtod(buf, nullptr) == d->get()) {
                t = buf;
                break;
            }
        }
        if (t.find_first_of(".eEn") == std::string::npos) t += ".0";
        return t;
    }
    if (const auto* b = node.as_boolean()) return b->get() ? "true" : "false";
    if (const auto* a = node.as_array()) {
        std::string out = "[";
        for (size_t k = 0; k < a->size(); ++k) out += (k ? ", " : "") + toml_text(*a->get(k));
        return out + "]";
    }
    return "";  // tables: refused by the caller
}

/// A value's part of a grid variant's name: the text without quotes, file-safe.
std::string name_part(const std::string& text) {
    std::string s;
    for (const char c : text) {
        if (c == '"' || c == '[' || c == ']' || c == ' ') continue;
        const bool ok = std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' ||
                        c == '_';
        s += ok ? c : '-';
    }
    return s;
}

bool valid_name(const std::string& name) {
    if (name.empty() || name[0] == '.') return false;
    for (const char c : name)
        if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' || c == '_'))
            return false;
    return true;
}

/// The dotted keys of a `set`/`grid` table: `{"optimize.objective" = "area"}` and
/// `{optimize = {objective = "area"}}` alike.
void flatten(const toml::table& table, const std::string& prefix,
             std::vector<std::pair<std::string, const toml::node*>>& out) {
    for (const auto& [k, v] : table) {
        const std::string key = prefix.empty() ? std::string(k.str()) : prefix + "." +
                                                                           std::string(k.str());
        if (const auto* sub = v.as_table()) flatten(*sub, key, out);
        else out.emplace_back(key, &v);
    }
}

class Reader {
public:
    explicit Reader(std::string path) : path_(std::move(path)) {}

    [[noreturn]] void fail(const std::string& what) const {
        throw engine::ConfigError(path_ + ": " + what);
    }

    /// Checks `key` = `value` against the config table, on a copy of `config`.
    void check(engine::Config& config, const std::string& key, const std::string& value,
               const std::string& where) const {
        try {
            engine::apply_setting(config, key, value, where);
        } catch (const engine::ConfigError& e) {
            // validate's messages name the key but not the file.
            const std::string m = e.what();
            if (m.rfind(where, 0) == 0) throw;
            throw engine::ConfigError(where + ": " + m);
        }
    }

    /// \throws engine::ConfigError "<where>: <key>: unknown key" (or why a key was retired).
    static void refuse_unknown(const std::string& key, const std::string& where) {
        if (engine::is_config_key(key)) return;
        engine::Config scratch;
        engine::apply_setting(scratch, key, "0", where);  // throws, naming the key
    }

    Settings settings(const toml::node& node, const std::string& where) const {
        const auto* table = node.as_table();
        if (table == nullptr) throw engine::ConfigError(where + ": expected a table of config keys");
        std::vector<std::pair<std::string, const toml::node*>> flat;
        flatten(*table, "", flat);
        Settings out;
        for (const auto& [key, value] : flat) {
            refuse_unknown(key, where);
            const std::string text = toml_text(*value);
            if (text.empty()) throw engine::ConfigError(where + ": " + key + ": bad value");
            out.emplace_back(key, text);
        }
        return out;
    }

    std::vector<std::string> inputs(const toml::node& node) const {
        std::vector<std::string> items;
        if (const auto* s = node.as_string()) items.push_back(s->get());
        else if (const auto* a = node.as_array())
            for (const auto& e : *a) {
                if (!e.is_string()) fail("inputs: expected strings (paths, globs, manifests)");
                items.push_back(*e.value<std::string>());
            }
        else fail("inputs: expected a string or an array of strings");
        std::vector<std::string> out;
        for (const auto& item : items) {
            const std::string p = resolve(item);
            if (p.find_first_of("*?[") == std::string::npos) {
                out.push_back(p);
                continue;
            }
            glob_t g{};
            const int rc = ::glob(p.c_str(), 0, nullptr, &g);
            if (rc != 0) {
                globfree(&g);
                fail("inputs: no file matches '" + item + "'");
            }
            for (size_t k = 0; k < g.gl_pathc; ++k) out.emplace_back(g.gl_pathv[k]);
            globfree(&g);
        }
        return out;
    }

    /// `p` relative to the file's folder (absolute paths stay).
    std::string resolve(const std::string& p) const {
        if (p.empty() || fs::path(p).is_absolute()) return p;
        return (fs::path(path_).parent_path() / p).lexically_normal().string();
    }

    [[nodiscard]] const std::string& path() const { return path_; }

private:
    std::string path_;
};

/// The grid's combinations of values, the first key varying slowest.
std::vector<Settings> expand_grid(const Reader& reader, const toml::table& grid,
                                  const std::string& where) {
    std::vector<Settings> combos{{}};
    std::vector<std::pair<std::string, const toml::node*>> flat;
    flatten(grid, "", flat);
    if (flat.empty()) reader.fail(where + ": grid: empty");
    for (const auto& [key, node] : flat) {
        Reader::refuse_unknown(key, reader.path() + ": " + where + ": grid");
        const auto* values = node->as_array();
        if (values == nullptr || values->empty())
            reader.fail(where + ": grid: " + key + ": expected a non-empty array of values");
        std::vector<Settings> next;
        for (const auto& c : combos)
            for (const auto& v : *values) {
                Settings s = c;
                s.emplace_back(key, toml_text(v));
                next.push_back(std::move(s));
            }
        combos = std::move(next);
    }
    return combos;
}

/// A grid variant's name: `<prefix>-` (if named) and `<key's last part>-<value>` per key.
std::string grid_name(const std::string& prefix, const Settings& values) {
    std::string name = prefix;
    for (const auto& [key, value] : values) {
        if (!name.empty()) name += "_";
        name += key.substr(key.rfind('.') + 1) + "-" + name_part(value);
    }
    return name;
}

}  // namespace

Experiment load_experiment(const std::string& path) {
    Experiment e;
    e.path = path;
    const Reader reader(path);
    std::ifstream file(path);
    if (!file) throw engine::IoError(path + ": cannot read the experiment file");
    const std::string text{std::istreambuf_iterator<char>(file),
                           std::istreambuf_iterator<char>()};
    toml::table table;
    try {
        table = toml::parse(text, path);
    } catch (const toml::parse_error& err) {
        reader.fail(std::string(err.description()) + " (line " +
                    std::to_string(err.source().begin.line) + ")");
    }
    static const std::set<std::string> kTop{"name", "description", "inputs", "config", "set",
                                            "variant"};
    for (const auto& [k, v] : table)
        if (kTop.count(std::string(k.str())) == 0)
            reader.fail(std::string(k.str()) +
                        ": unknown key (name, description, inputs, config, set, [[variant]])");
    if (!table["name"].is_string()) reader.fail("name: expected the experiment's name");
    e.name = *table["name"].value<std::string>();
    if (!valid_name(e.name)) reader.fail("name: '" + e.name + "' is not [A-Za-z0-9_.-]+");
    e.description = table["description"].value_or(std::string());
    if (const auto* node = table.get("inputs")) e.inputs = reader.inputs(*node);
    engine::Config base;
    if (const auto* node = table.get("config")) {
        if (!node->is_string()) reader.fail("config: expected a config file's path");
        e.config_file = reader.resolve(*node->value<std::string>());
        base = engine::load_config(e.config_file);
    }
    if (const auto* node = table.get("set")) {
        const std::string where = path + ": set";
        e.base_settings = reader.settings(*node, where);
        for (const auto& [key, value] : e.base_settings) reader.check(base, key, value, where);
    }
    const auto* variants = table["variant"].as_array();
    if (variants == nullptr || variants->empty())
        reader.fail("no [[variant]]: give at least one (name and set, or grid)");
    std::set<std::string> names;
    for (size_t i = 0; i < variants->size(); ++i) {
        const auto* v = variants->get(i)->as_table();
        if (v == nullptr) reader.fail("variant: expected [[variant]] tables");
        const std::string name = (*v)["name"].value_or(std::string());
        const std::string where =
            name.empty() ? "variant " + std::to_string(i + 1) : "variant '" + name + "'";
        for (const auto& [k, val] : *v)
            if (k.str() != "name" && k.str() != "set" && k.str() != "grid")
                reader.fail(where + ": " + std::string(k.str()) + ": unknown key (name, set, grid)");
        Settings own;
        if (const auto* s = v->get("set")) own = reader.settings(*s, path + ": " + where);
        std::vector<std::pair<std::string, Settings>> expanded;
        if (const auto* g = v->get("grid")) {
            if (!g->is_table()) reader.fail(where + ": grid: expected a table of value arrays");
            for (auto& combo : expand_grid(reader, *g->as_table(), where)) {
                Settings all = own;
                all.insert(all.end(), combo.begin(), combo.end());
                expanded.emplace_back(grid_name(name, combo), std::move(all));
            }
        } else {
            if (name.empty()) reader.fail(where + ": name: a variant without grid needs a name");
            expanded.emplace_back(name, own);
        }
        for (auto& [vname, settings] : expanded) {
            for (const auto& kv : settings)
                if (kv.first.rfind("run.", 0) == 0)
                    reader.fail(where + ": " + kv.first +
                                ": [run] keys apply to the whole experiment: give them in [set]");
            if (!valid_name(vname))
                reader.fail(where + ": name '" + vname + "' is not [A-Za-z0-9_.-]+");
            if (!names.insert(vname).second)
                reader.fail(where + ": name '" + vname + "' is used twice");
            ExperimentVariant variant;
            variant.name = vname;
            variant.settings = settings;
            variant.config = base;
            for (const auto& [key, value] : settings)
                reader.check(variant.config, key, value, path + ": variant '" + vname + "'");
            e.variants.push_back(std::move(variant));
        }
    }
    // The variants run over the same objects: the keys that decide what an object is agree.
    const auto& first = e.variants.front().config.input;
    for (const auto& v : e.variants) {
        const auto& in = v.config.input;
        const char* key = in.binary != first.binary           ? "input.binary"
                          : in.labels != first.labels         ? "input.labels"
                          : in.max_voxels != first.max_voxels ? "input.max_voxels"
                                                              : nullptr;
        if (key != nullptr)
            reader.fail("variant '" + v.name + "': " + key +
                        ": differs between variants (they must see the same objects)");
    }
    return e;
}

std::vector<std::string> set_arguments(const Experiment& experiment,
                                       const ExperimentVariant& variant) {
    std::vector<std::string> args;
    for (const auto* s : {&experiment.base_settings, &variant.settings})
        for (const auto& [key, value] : *s) {
            args.emplace_back("--set");
            args.push_back(key + "=" + value);
        }
    return args;
}

}  // namespace voxsphere::apps
