#include "apps/python_script.h"

#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>

#include "engine/errors.h"

extern char** environ;

namespace voxsphere::apps {

namespace fs = std::filesystem;

fs::path find_script(const char* name) {
    std::vector<fs::path> candidates;
    if (const char* env = std::getenv("VOXSPHERE_SCRIPTS_DIR")) candidates.emplace_back(env);
    candidates.emplace_back(fs::path(VOXSPHERE_SOURCE_DIR) / "scripts");
    std::error_code ec;
    const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
    if (!ec) {
        candidates.push_back(exe.parent_path().parent_path() / "scripts");
        candidates.push_back(exe.parent_path().parent_path() / "share" / "voxsphere" / "scripts");
    }
    for (const auto& dir : candidates)
        if (fs::is_regular_file(dir / name, ec)) return dir / name;
    std::string tried;
    for (const auto& dir : candidates) tried += " " + (dir / name).string();
    throw engine::IoError(std::string("cannot find the script ") + name + " (tried" + tried +
                          "; set VOXSPHERE_SCRIPTS_DIR)");
}

std::string python() {
    if (const char* env = std::getenv("VOXSPHERE_PYTHON")) return env;
    std::error_code ec;
    return fs::exists("/usr/bin/python3", ec) ? "/usr/bin/python3" : "python3";
}

int run_process(const std::vector<std::string>& args) {
    std::vector<char*> argv;
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    pid_t pid = 0;
    if (posix_spawnp(&pid, argv[0], nullptr, nullptr, argv.data(), environ) != 0) return -1;
    int status = 0;
    if (waitpid(pid, &status, 0) < 0) return -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

bool run_script(const char* name, const std::string& argument, const char* what) {
    const fs::path script = find_script(name);
    const int code = run_process({python(), script.string(), argument});
    if (code == kScriptMissingModules || code < 0) {
        std::fprintf(stderr,
                     "voxsphere: %s: %s %s %s; the pictures need Debian's python3-numpy, "
                     "python3-h5py and python3-matplotlib (apt-get install python3-numpy "
                     "python3-h5py python3-matplotlib)\n",
                     what, python().c_str(), script.c_str(),
                     code < 0 ? "could not run" : "is missing a Python module");
        return false;
    }
    if (code != 0) {
        std::fprintf(stderr, "voxsphere: %s: %s failed (exit %d): see its message\n", what,
                     script.c_str(), code);
        return false;
    }
    return true;
}

}  // namespace voxsphere::apps
