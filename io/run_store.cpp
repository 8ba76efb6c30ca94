#include "io/run_store.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cinttypes>
#include <cstdio>
#include <cctype>
#include <cstring>
#include <filesystem>
#include <system_error>

#include "engine/errors.h"
#include "io/store.h"

namespace voxsphere::io {

namespace {

namespace fs = std::filesystem;

struct Part {
    int64_t generation = 0;
    int64_t sequence = 0;
    std::string path;
};

/// "g<G>-<sequence>.h5" → (G, sequence); false for any other name (temporaries included).
bool parse_part(const std::string& name, Part& part) {
    long long g = 0, q = 0;
    int used = 0;
    if (std::sscanf(name.c_str(), "g%lld-%lld.h5%n", &g, &q, &used) != 2) return false;
    if (static_cast<size_t>(used) != name.size() || g < 0 || q < 0) return false;
    part.generation = g;
    part.sequence = q;
    return true;
}

std::string part_name(int64_t generation, int64_t sequence) {
    char buffer[64];
    std::snprintf(buffer, sizeof buffer, "g%06" PRId64 "-%012" PRId64 ".h5", generation,
                  sequence);
    return buffer;
}

std::vector<Part> list_parts(const std::string& path) {
    std::vector<Part> parts;
    std::error_code ec;
    const fs::path folder = parts_folder(path);
    if (!fs::is_directory(folder, ec)) return parts;
    for (const auto& entry : fs::directory_iterator(folder, ec)) {
        Part p;
        if (!parse_part(entry.path().filename().string(), p)) continue;
        p.path = entry.path().string();
        parts.push_back(std::move(p));
    }
    std::sort(parts.begin(), parts.end(), [](const Part& a, const Part& b) {
        return a.generation != b.generation ? a.generation < b.generation
                                            : a.sequence < b.sequence;
    });
    return parts;
}

[[noreturn]] void fail_io(const std::string& what, int error) {
    throw engine::IoError(what + ": " +
                          (error == ENOSPC ? std::string("write failed (disk full?)")
                                           : std::string(std::strerror(error))));
}

/// fsync of a file or folder: the rename that follows must not reach the disk before the data.
void sync_path(const std::string& path) {
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) fail_io(path + ": open for fsync", errno);
    const int r = ::fsync(fd);
    const int error = errno;
    ::close(fd);
    if (r != 0 && error != EINVAL) fail_io(path + ": fsync", error);  // EINVAL: not syncable
}

void rename_durably(const std::string& from, const std::string& to, bool durable) {
    if (durable) sync_path(from);
    std::error_code ec;
    fs::rename(from, to, ec);
    if (ec) fail_io(to + ": rename", ec.value());
    if (durable) sync_path(fs::path(to).parent_path().empty()
                               ? std::string(".")
                               : fs::path(to).parent_path().string());
}

void remove_quietly(const std::string& path) {
    std::error_code ec;
    fs::remove(path, ec);
}

/// Deletes temporaries and parts of generations below `generation` (absorbed already).
void remove_stale(const std::string& path, int64_t generation) {
    std::error_code ec;
    const fs::path folder = parts_folder(path);
    if (fs::is_directory(folder, ec)) {
        for (const auto& entry : fs::directory_iterator(folder, ec)) {
            Part p;
            const std::string name = entry.path().filename().string();
            const bool stale_part = parse_part(name, p) && p.generation < generation;
            if (stale_part || entry.path().extension() == ".tmp") remove_quietly(entry.path());
        }
    }
    remove_quietly(path + ".compact.tmp");
    remove_quietly(path + ".create.tmp");
    remove_quietly(path + ".work.tmp");
    if (fs::is_directory(folder, ec) && fs::is_empty(folder, ec)) fs::remove(folder, ec);
}

void check_hash(const std::string& path, const StoreReader& store, const std::string& hash) {
    if (store.config_hash() != hash)
        throw engine::IoError(path + ": holds results of another config (config hash " +
                              store.config_hash() + ", this run " + hash +
                              "): use --overwrite to replace them or --new-experiment NAME to "
                              "keep both");
}

/// A copy `tmp` of the main file `path`, opened for appending.
std::unique_ptr<StoreWriter> open_copy(const std::string& path, const std::string& tmp) {
    std::error_code ec;
    fs::copy_file(path, tmp, fs::copy_options::overwrite_existing, ec);
    if (ec) fail_io(tmp + ": copy of the main file", ec.value());
    return std::make_unique<StoreWriter>(tmp, StoreWriter::AppendExisting{});
}

/// Appends to `writer` the objects of `parts` whose ids are not in `ids` (which gains them);
/// every part must have the config hash `hash`. Returns how many it appended.
int64_t append_parts(StoreWriter& writer, const std::vector<std::string>& parts,
                     const std::string& hash, std::unordered_set<std::string>& ids) {
    int64_t added = 0;
    for (const auto& part : parts) {
        const StoreReader store(part);
        check_hash(part, store, hash);
        for (const auto& row : store.index()) {
            if (!ids.insert(row.id).second) continue;  // in the main file already
            writer.append(store.read_object(row.id));
            ++added;
        }
    }
    return added;
}

/// Closes the copy `tmp` as generation `generation` and renames it over the main file `path`.
void seal(StoreWriter& writer, const std::string& tmp, const std::string& path,
          int64_t generation, bool durable) {
    writer.set_generation(generation);
    writer.close();
    rename_durably(tmp, path, durable);
}

/// compact_store, refusing a main file whose config hash is not `*expected_hash` (if given).
int64_t compact(const std::string& path, bool durable, const std::string* expected_hash) {
    int64_t generation = 0;
    std::unordered_set<std::string> ids;
    std::string hash;
    {
        const StoreReader main(path);
        if (expected_hash != nullptr) check_hash(path, main, *expected_hash);
        generation = main.generation();
        hash = main.config_hash();
        for (const auto& row : main.index()) ids.insert(row.id);
    }
    const std::vector<std::string> parts = pending_parts(path, generation);
    if (parts.empty()) {
        remove_stale(path, generation);
        return 0;
    }
    const std::string tmp = path + ".compact.tmp";
    int64_t added = 0;
    try {
        const auto writer = open_copy(path, tmp);
        added = append_parts(*writer, parts, hash, ids);
        seal(*writer, tmp, path, generation + 1, durable);
    } catch (...) {
        remove_quietly(tmp);
        throw;
    }
    remove_stale(path, generation + 1);
    return added;
}

bool valid_name(const std::string& name) {
    if (name.empty() || name[0] == '.') return false;
    return std::all_of(name.begin(), name.end(), [](char c) {
        return std::isalnum(static_cast<unsigned char>(c)) != 0 || c == '_' || c == '-' ||
               c == '.';
    });
}

}  // namespace

std::string parts_folder(const std::string& path) { return path + ".parts"; }

std::string experiment_path(const std::string& path, const std::string& name) {
    if (name.empty()) return path;
    if (!valid_name(name))
        throw engine::InvalidInput("experiment name '" + name +
                                   "': use letters, digits, '_', '-' and '.' only");
    return (fs::path(path + ".experiments") / (name + ".h5")).string();
}

std::string make_experiment_path(const std::string& path, const std::string& name) {
    const std::string out = experiment_path(path, name);
    if (name.empty()) return out;
    std::error_code ec;
    fs::create_directories(path + ".experiments", ec);
    if (ec) throw engine::IoError(path + ".experiments: cannot create: " + ec.message());
    return out;
}

std::vector<std::string> experiments(const std::string& path) {
    std::vector<std::string> names;
    std::error_code ec;
    const fs::path folder = path + ".experiments";
    if (!fs::is_directory(folder, ec)) return names;
    for (const auto& entry : fs::directory_iterator(folder, ec))
        if (entry.path().extension() == ".h5") names.push_back(entry.path().stem().string());
    std::sort(names.begin(), names.end());
    return names;
}

std::vector<std::string> pending_parts(const std::string& path, int64_t generation) {
    std::vector<std::string> out;
    for (const auto& p : list_parts(path))
        if (p.generation == generation) out.push_back(p.path);
    return out;
}

std::string config_hash(const std::string& config_toml_without_run) {
    // FNV-1a, 64 bit: a fingerprint of the config text, not a security measure.
    uint64_t h = 14695981039346656037ULL;
    for (const unsigned char c : config_toml_without_run) {
        h ^= c;
        h *= 1099511628211ULL;
    }
    char buffer[32];
    std::snprintf(buffer, sizeof buffer, "%016" PRIx64, h);
    return buffer;
}

void prepare_store(const std::string& path, const std::string& config_toml,
                   const std::string& hash, bool overwrite, bool durable) {
    std::error_code ec;
    if (overwrite) {
        fs::remove_all(parts_folder(path), ec);
        if (fs::exists(path, ec) && !fs::remove(path, ec))
            throw engine::IoError(path + ": cannot replace: " + ec.message());
    }
    if (fs::exists(path, ec)) {
        compact(path, durable, &hash);  // also deletes left-over temporaries and old parts
        return;
    }
    // A fresh store: an empty main file, written aside and renamed into place.
    const std::string tmp = path + ".create.tmp";
    remove_quietly(tmp);
    fs::remove_all(parts_folder(path), ec);
    {
        StoreWriter writer(tmp, config_toml, true, StoreTags{0, hash});
        writer.close();
    }
    rename_durably(tmp, path, durable);
}

int64_t compact_store(const std::string& path, bool durable) {
    return compact(path, durable, nullptr);
}

StoreLock::StoreLock(const std::string& path) {
    const std::string lock = path + ".lock";
    fd_ = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd_ < 0) fail_io(path + ": cannot create the store's lock file " + lock, errno);
    if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
        const int error = errno;
        ::close(fd_);
        fd_ = -1;
        if (error == EWOULDBLOCK)
            throw engine::IoError(path + ": another voxsphere process is writing this store");
        fail_io(lock + ": lock", error);
    }
}

StoreLock::~StoreLock() {
    if (fd_ >= 0) ::close(fd_);  // releases the flock
}

RunStore::RunStore(const std::string& path, const std::string& config_toml,
                   const std::string& hash, bool durable, bool merges)
    : path_(path), parts_(parts_folder(path)), config_toml_(config_toml), config_hash_(hash),
      durable_(durable) {
    {
        const StoreReader main(path);
        // The reader opens older stores; a run appends only to a store of this version.
        if (main.format_version() < kStoreFormatVersion)
            throw engine::IoError(path + ": store format version " +
                                  std::to_string(main.format_version()) +
                                  " is older than this voxsphere appends to (" +
                                  std::to_string(kStoreFormatVersion) +
                                  "); run again with --overwrite to rewrite it");
        check_hash(path, main, hash);
        generation_ = main.generation();
        for (const auto& row : main.index()) {
            finished_.insert(row.id);
            if (row.status != "done") failed_.insert(row.id);
            in_work_.insert(row.id);
        }
    }
    for (const auto& part : pending_parts(path, generation_)) {
        const StoreReader store(part);
        for (const auto& row : store.index()) {
            finished_.insert(row.id);
            if (row.status != "done") failed_.insert(row.id);
        }
    }
    std::error_code ec;
    fs::create_directories(parts_, ec);
    if (ec) throw engine::IoError(parts_ + ": cannot create: " + ec.message());
    merges_ = merges;
    if (merges) work_path_ = path + ".work.tmp";
}

void RunStore::open_work() {
    if (work_ || !merges_) return;
    // Made on the first object: a resumed run with nothing left to do copies nothing.
    work_ = open_copy(path_, work_path_);
}

RunStore::~RunStore() {
    if (work_) {
        work_.reset();  // a run that did not finish: its objects are in the parts
        remove_quietly(work_path_);
    }
}

void RunStore::commit(const engine::ObjectRecord& record, int64_t sequence) {
    const std::string name = part_name(generation_, sequence);
    const std::string final_path = (fs::path(parts_) / name).string();
    const std::string tmp = final_path + ".tmp";
    try {
        StoreWriter writer(tmp, config_toml_, true, StoreTags{generation_, config_hash_, true});
        writer.append(record);
        writer.close();
        rename_durably(tmp, final_path, durable_);
        own_parts_.insert(final_path);
        finished_.insert(record.id);
        ++committed_;
        // The working copy needs no fsync per object: after a kill the parts are the truth.
        if (merges_ && in_work_.insert(record.id).second) {
            open_work();
            work_->append(record);
        }
    } catch (const engine::IoError& e) {
        remove_quietly(tmp);
        // Name the store, not the temporary part, and keep HDF5's reason.
        std::string reason = e.what();
        for (const std::string* p : {&tmp, static_cast<const std::string*>(&work_path_)})
            if (!p->empty() && reason.rfind(*p, 0) == 0) reason = reason.substr(p->size());
        throw engine::IoError(path_ + ": object '" + record.id + "'" + reason);
    } catch (...) {
        remove_quietly(tmp);
        throw;
    }
}

void RunStore::finish() {
    if (!merges_)
        throw engine::InvalidInput(path_ + ": finish() on a process that does not merge");
    std::vector<std::string> foreign;
    for (const auto& part : pending_parts(path_, generation_))
        if (own_parts_.count(part) == 0) foreign.push_back(part);  // own: appended already
    if (!work_ && foreign.empty()) return;  // nothing new: the main file stays as it is
    try {
        open_work();
        (void)append_parts(*work_, foreign, config_hash_, in_work_);
        seal(*work_, work_path_, path_, generation_ + 1, durable_);
    } catch (const engine::IoError& e) {
        std::string reason = e.what();
        if (reason.rfind(work_path_, 0) == 0) reason = path_ + reason.substr(work_path_.size());
        throw engine::IoError(reason);
    }
    work_.reset();
    remove_stale(path_, generation_ + 1);
}

}  // namespace voxsphere::io
