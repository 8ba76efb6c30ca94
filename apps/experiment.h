#pragma once
/// Experiment files (docs/experiments.md): a name, optional inputs, a base config and the
/// variants to run over the same objects, read and checked against the config table before
/// anything runs.
#include <string>
#include <utility>
#include <vector>

#include "engine/config.h"

namespace voxsphere::apps {

/// One variant: its name (the store is DIR/<name>.h5), its settings on top of the base config
/// (key, TOML value text: what `voxsphere run --set key=value` takes) and the effective config.
struct ExperimentVariant {
    std::string name;
    std::vector<std::pair<std::string, std::string>> settings;
    engine::Config config;
};

struct Experiment {
    std::string path;         ///< the file
    std::string name;         ///< `name`
    std::string description;  ///< `description` (optional)
    /// `inputs`: paths resolved against the file's folder, globs expanded (sorted).
    std::vector<std::string> inputs;
    std::string config_file;  ///< `config`: the base config file (resolved), or "" (defaults)
    std::vector<std::pair<std::string, std::string>> base_settings;  ///< `[set]`
    std::vector<ExperimentVariant> variants;  ///< named variants and expanded grids, in order
};

/// Reads an experiment file: top-level `name`, `description`, `inputs`, `config`, `[set]` and
/// `[[variant]]` tables with `name`, `set` and `grid` (a grid expands to one variant per value,
/// or per combination of several keys' values, named from the values). Every key is checked
/// against the config table and every effective config validated.
/// \throws engine::ConfigError, one line naming the file and the key ("<file>: variant 'area':
/// optimize.objectiv: unknown key"), engine::IoError for an unreadable file.
[[nodiscard]] Experiment load_experiment(const std::string& path);

/// `--set` arguments of a variant's settings (base settings first), for `run` command lines.
[[nodiscard]] std::vector<std::string> set_arguments(const Experiment& experiment,
                                                     const ExperimentVariant& variant);

}  // namespace voxsphere::apps
