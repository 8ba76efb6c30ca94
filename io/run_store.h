#pragma once
/// A store that survives being killed (DESIGN §4, issue #8). On disk a store is
///   STORE            the main file: a whole store, only ever replaced by an atomic rename;
///   STORE.parts/     committed objects, one store file each, `g<G>-<sequence>.h5`.
/// A run commits every finished object as a part: written as `*.tmp`, flushed to disk (fsync,
/// unless `durable` is off) and renamed, so a part that exists is whole. Compaction copies the
/// main file, appends the parts of the main file's generation G in sequence order, sets
/// generation G+1, renames the copy over the main file and then deletes the absorbed parts
/// (parts of a generation below the main file's are left-overs of a kill between the rename and
/// the deletion: ignored and deleted). A kill at any moment therefore leaves the main file
/// whole and every committed object in it or in a part; rerunning the same command compacts the
/// parts and skips every object already in the store (done or failed).
///
/// Readers (StoreReader) read the main file; `pending_parts` tells them what a compaction would
/// still add. MPI ranks (apps/mpi.h) commit parts into the same folder; rank 0 prepares and
/// compacts. Only io/store.cpp touches HDF5: this file works with StoreWriter/StoreReader and
/// the file system.
#include <cstdint>
#include <memory>
#include <string>
#include <unordered_set>
#include <vector>

#include "engine/object_record.h"

namespace voxsphere::io {

class StoreWriter;

/// The folder of committed parts of the store at `path` (`path` + ".parts").
[[nodiscard]] std::string parts_folder(const std::string& path);

/// The main file of experiment `name` of the store at `path` (`path`.experiments/`name`.h5);
/// an empty name is the store itself. \throws engine::InvalidInput for a name that is not
/// [A-Za-z0-9_.-]+ (or starts with a dot).
[[nodiscard]] std::string experiment_path(const std::string& path, const std::string& name);

/// experiment_path, creating the experiments' folder for a non-empty name (the store's own folder
/// must exist). \throws engine::InvalidInput, engine::IoError.
[[nodiscard]] std::string make_experiment_path(const std::string& path, const std::string& name);

/// Names of the experiments kept beside the store at `path` (sorted).
[[nodiscard]] std::vector<std::string> experiments(const std::string& path);

/// Committed parts of generation `generation` (paths, in sequence order).
[[nodiscard]] std::vector<std::string> pending_parts(const std::string& path,
                                                     int64_t generation);

/// Prepares `path` for a run (call it on one process): creates the main file if there is none
/// (atomically), or with `overwrite` replaces the store and its parts; otherwise refuses a store
/// whose config hash differs from `config_hash`, deletes left-over temporary files and compacts
/// the parts of an interrupted run. \throws engine::IoError naming the store and the reason.
void prepare_store(const std::string& path, const std::string& config_toml,
                   const std::string& config_hash, bool overwrite, bool durable);

/// Appends the committed parts of the main file's generation to the main file (see above) and
/// returns how many objects it added. \throws engine::IoError (the store stays as it was).
int64_t compact_store(const std::string& path, bool durable);

/// An exclusive lock on `path`.lock (flock) for the one process that prepares, compacts or
/// overwrites the store; the kernel releases it when the process ends, a kill included.
class StoreLock {
public:
    /// \throws engine::IoError if another process holds it ("another voxsphere writes ...").
    explicit StoreLock(const std::string& path);
    ~StoreLock();
    StoreLock(const StoreLock&) = delete;
    StoreLock& operator=(const StoreLock&) = delete;

private:
    int fd_ = -1;
};

/// Commits the objects of a run into a prepared store. The merging process (rank 0) also
/// appends every committed object to a working copy of the main file (`path`.work.tmp), which
/// finish() renames over the main file: the parts are only read back from disk after a kill,
/// or for other ranks' objects.
class RunStore {
public:
    /// Opens the prepared store `path` (its main file and pending parts) and collects the ids
    /// already in it. \throws engine::IoError, also if the config hash differs.
    RunStore(const std::string& path, const std::string& config_toml,
             const std::string& config_hash, bool durable, bool merges = true);
    ~RunStore();
    RunStore(const RunStore&) = delete;
    RunStore& operator=(const RunStore&) = delete;

    /// Merging process only, after every process committed its objects: appends the parts
    /// the working copy lacks, bumps the generation, renames the copy over the main file and
    /// deletes the parts. \throws engine::IoError (the main file and the parts stay as they
    /// were).
    void finish();

    /// Ids already in the store (done or failed): a resumed run skips them.
    [[nodiscard]] const std::unordered_set<std::string>& finished() const { return finished_; }
    /// Those of finished() that are failure records (a resumed run's exit code counts them).
    [[nodiscard]] const std::unordered_set<std::string>& failed() const { return failed_; }

    /// Writes `record` as the part `sequence` (unique within the run). Durable on return.
    /// \throws engine::IoError on a write error (disk full names the store), InvalidInput for a
    /// record the store refuses.
    void commit(const engine::ObjectRecord& record, int64_t sequence);

    [[nodiscard]] int64_t committed() const { return committed_; }

private:
    void open_work();

    std::string path_, parts_, config_toml_, config_hash_, work_path_;
    bool durable_ = true;
    bool merges_ = true;
    int64_t generation_ = 0;
    int64_t committed_ = 0;
    std::unordered_set<std::string> finished_, failed_;
    std::unique_ptr<StoreWriter> work_;             ///< the working copy (merging process)
    std::unordered_set<std::string> in_work_;       ///< ids in the working copy
    std::unordered_set<std::string> own_parts_;     ///< part file names this process wrote
};

/// The hash of the part of a config that decides results (everything but [run]) — what a
/// resumed run must match. `config_toml_without_run` is engine::to_toml of that part.
[[nodiscard]] std::string config_hash(const std::string& config_toml_without_run);

}  // namespace voxsphere::io
