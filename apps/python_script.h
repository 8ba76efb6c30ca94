#pragma once
/// The Python scripts the commands run (scripts/*.py, matplotlib): where they are, which
/// python runs them, and running them without a shell.
#include <filesystem>
#include <string>
#include <vector>

namespace voxsphere::apps {

/// The scripts' exit code for a failed import (numpy, h5py, matplotlib missing).
inline constexpr int kScriptMissingModules = 4;

/// A script of scripts/: $VOXSPHERE_SCRIPTS_DIR, the source tree this binary was built from, or a
/// folder next to the executable (build/../scripts, bin/../share/voxsphere/scripts).
/// \throws engine::IoError naming the places tried.
[[nodiscard]] std::filesystem::path find_script(const char* name);

/// Debian's python (the one with python3-matplotlib), unless $VOXSPHERE_PYTHON says otherwise.
[[nodiscard]] std::string python();

/// Runs argv (no shell); returns its exit code (−1 if it could not start or was killed).
[[nodiscard]] int run_process(const std::vector<std::string>& args);

/// Runs `script` (found by find_script) on `argument`; on failure prints why, naming the
/// Debian packages when a module is missing, and returns false.
[[nodiscard]] bool run_script(const char* script, const std::string& argument, const char* what);

}  // namespace voxsphere::apps
