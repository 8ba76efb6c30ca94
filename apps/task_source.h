#pragma once
/// The object tasks of a run's inputs (files, label maps, manifests) and what the run does with
/// each: shared by `run` and `experiment`.
#include <deque>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <unordered_set>
#include <vector>

#include "apps/inputs.h"
#include "apps/progress.h"
#include "engine/config.h"
#include "engine/run_graph.h"

namespace voxsphere::apps {

/// Produces the object tasks: one file at a time is read; a label map gives one task per label.
class TaskSource {
public:
    /// `finished`: ids already in the store (skipped); objects are numbered in input order
    /// and rank `rank` of `ranks` takes those with number % ranks == rank.
    TaskSource(std::vector<InputFile> files, const engine::Config& config, Progress& progress,
               const std::unordered_set<std::string>& finished,
               const std::unordered_set<std::string>& failed, int rank, int ranks)
        : files_(std::move(files)), config_(config), progress_(progress), finished_(finished),
          failed_(failed), rank_(rank), ranks_(ranks) {}

    std::optional<engine::ObjectTask> next() {
        while (pending_.empty()) {
            if (file_ >= files_.size()) return std::nullopt;
            load(files_[file_++]);
            // Until every file is read, each unread file counts as one object (a lower bound).
            progress_.set_total(emitted_ + static_cast<int64_t>(pending_.size()) +
                                    static_cast<int64_t>(files_.size() - file_),
                                file_ >= files_.size());
        }
        engine::ObjectTask task = std::move(pending_.front());
        pending_.pop_front();
        ++emitted_;
        return task;
    }

    /// Input files not read yet (each holds one object or more).
    [[nodiscard]] int64_t unread_files() const {
        return static_cast<int64_t>(files_.size() - file_);
    }
    [[nodiscard]] int64_t skipped() const { return skipped_; }
    /// Of skipped(), the failure records.
    [[nodiscard]] int64_t skipped_failed() const { return skipped_failed_; }

private:
    void add(engine::ObjectTask task);
    void skip(const std::string& id);
    void load(const InputFile& file);

    /// The tasks of the objects of `image`, read from `file`.
    void add_objects(const InputFile& file, const std::string& stem,
                     const std::shared_ptr<engine::LabelImage>& image);

    /// The tasks pending_[first...] of `image` keep their objects' voxels (stages::crop_label:
    /// one bit per voxel of each box) and the image's frame, not its labels, so that the image
    /// is freed once it is cropped, before the next file is read, and an object in flight holds
    /// its box and its own arrays only. When the crops together would outweigh the labels
    /// (many labels with large overlapping boxes), the tasks share the image instead.
    void crop_tasks(const std::shared_ptr<engine::LabelImage>& image, size_t first);

    std::vector<InputFile> files_;
    const engine::Config& config_;
    Progress& progress_;
    const std::unordered_set<std::string>& finished_;
    const std::unordered_set<std::string>& failed_;
    int rank_ = 0, ranks_ = 1;
    size_t file_ = 0;
    int64_t emitted_ = 0, number_ = 0, skipped_ = 0, skipped_failed_ = 0;
    std::deque<engine::ObjectTask> pending_;
    std::set<std::string> ids_;
    std::string current_metadata_;
};

/// Rough peak bytes of processing `task` (RunOptions::memory_limit_bytes).
[[nodiscard]] int64_t estimate_bytes(const engine::ObjectTask& task);

/// The config without its [run] section: what decides the results (the config hash).
[[nodiscard]] engine::Config results_config(engine::Config config);

/// This machine's host name ("" if unknown), for the records' provenance.
[[nodiscard]] std::string host_name();

/// Runs the pipeline of `config` on `task` into `record` (RunCallbacks::process).
void process_task(const engine::ObjectTask& task, const engine::Config& config,
                  engine::ObjectRecord& record);

}  // namespace voxsphere::apps
