#include <algorithm>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <memory>
#include <set>
#include <unistd.h>
#include <unordered_set>

#include "apps/commands.h"
#include "apps/inputs.h"
#include "apps/mpi.h"
#include "apps/progress.h"
#include "engine/errors.h"
#include "engine/phantoms.h"
#include "engine/run_graph.h"
#include "io/image_io.h"
#include "io/run_store.h"
#include "io/store.h"
#include "stages/extract.h"
#include "stages/pipeline.h"

namespace voxsphere::apps {

namespace {

engine::ObjectTask make_task(std::shared_ptr<const engine::LabelImage> image, int64_t label,
                             std::string id, std::string source, std::string error) {
    engine::ObjectTask task;
    task.image = std::move(image);
    task.label = label;
    task.id = std::move(id);
    task.source = std::move(source);
    task.error = std::move(error);
    return task;
}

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

    [[nodiscard]] int64_t skipped() const { return skipped_; }
    /// Of skipped(), the failure records.
    [[nodiscard]] int64_t skipped_failed() const { return skipped_failed_; }

private:
    void add(engine::ObjectTask task) {
        const bool duplicate = !ids_.insert(task.id).second;
        const int64_t number = number_++;
        if (number % ranks_ != rank_) return;  // another MPI rank's object
        if (!duplicate && finished_.count(task.id) != 0) {
            skip(task.id);  // in the store already: a resumed run does not redo it
            return;
        }
        if (duplicate && task.error.empty())
            task.error = "duplicate object id '" + task.id + "' (ids must be unique in a run)";
        // A duplicate's failure record cannot enter the store under the same id: it is reported
        // under a derived id.
        if (duplicate) task.id += "#" + std::to_string(number);
        task.sequence = number;
        task.metadata = current_metadata_;
        pending_.push_back(std::move(task));
    }

    void skip(const std::string& id) {
        ++skipped_;
        if (failed_.count(id) != 0) ++skipped_failed_;
    }

    void load(const InputFile& file) {
        const std::string stem = file.id.empty() ? io::file_stem(file.path) : file.id;
        current_metadata_ = file.metadata;
        // A file of one object (binary mask, or a manifest row with label and id) whose id is in
        // the store already is not even read.
        if (config_.input.binary || (file.label >= 0 && !file.id.empty())) {
            if (finished_.count(stem) != 0 && ids_.count(stem) == 0) {
                ids_.insert(stem);
                const int64_t number = number_++;
                if (number % ranks_ == rank_) skip(stem);
                return;
            }
        }
        std::shared_ptr<engine::LabelImage> image;
        try {
            io::ReadOptions ro;
            ro.max_voxels = config_.input.max_voxels;
            image = std::make_shared<engine::LabelImage>(io::read_label_image(file.path, ro));
        } catch (const std::exception& e) {
            add(make_task(nullptr, 0, stem, file.path, e.what()));
            return;
        }
        const size_t first = pending_.size();
        add_objects(file, stem, image);
        crop_tasks(image, first);
    }

    /// The tasks of the objects of `image`, read from `file`.
    void add_objects(const InputFile& file, const std::string& stem,
                     const std::shared_ptr<engine::LabelImage>& image) {
        const auto counts = stages::label_boxes(*image);
        auto id_for = [&](int64_t label, bool label_map) {
            return label_map ? stem + "_label" + std::to_string(label) : stem;
        };
        if (config_.input.binary) {
            if (counts.empty()) {
                add(make_task(nullptr, 0, stem, file.path, file.path + ": empty mask"));
                return;
            }
            engine::ObjectTask task = make_task(image, 0, stem, file.path, "");
            task.box_lo = counts[0].lo;
            task.box_hi = counts[0].hi;
            for (const auto& c : counts)
                for (int a = 0; a < 3; ++a) {
                    task.box_lo[a] = std::min(task.box_lo[a], c.lo[a]);
                    task.box_hi[a] = std::max(task.box_hi[a], c.hi[a]);
                }
            add(std::move(task));
            return;
        }
        // DESIGN §5 ids: a binary mask is `<stem>`, the labels of a label map `<stem>_label<v>`;
        // a manifest row with both label and id uses its id as it is.
        std::vector<int64_t> wanted;
        bool label_map = counts.size() > 1;
        if (file.label >= 0) {
            wanted.push_back(file.label);
            if (!file.id.empty()) label_map = false;
        } else if (!config_.input.labels.empty()) {
            wanted = config_.input.labels;
            label_map = true;
        } else {
            for (const auto& c : counts) wanted.push_back(c.label);
        }
        if (wanted.empty()) {
            add(make_task(nullptr, 0, stem, file.path, file.path + ": empty mask (no non-zero voxel)"));
            return;
        }
        for (int64_t label : wanted) {
            const auto where = std::find_if(counts.begin(), counts.end(),
                                            [&](const auto& c) { return c.label == label; });
            engine::ObjectTask task = make_task(image, label, id_for(label, label_map), file.path, "");
            if (where == counts.end()) {
                task.error = file.path + ": label " + std::to_string(label) + ": empty mask";
            } else {
                task.box_lo = where->lo;
                task.box_hi = where->hi;
            }
            add(std::move(task));
        }
    }

    /// The tasks pending_[first...] of `image` keep their objects' voxels (stages::crop_label:
    /// one bit per voxel of each box) and the image's frame, not its labels, so that the image
    /// is freed once it is cropped, before the next file is read, and an object in flight holds
    /// its box and its own arrays only. When the crops together would outweigh the labels
    /// (many labels with large overlapping boxes), the tasks share the image instead.
    void crop_tasks(const std::shared_ptr<engine::LabelImage>& image, size_t first) {
        auto known = [](const engine::ObjectTask& t) { return t.box_hi[0] >= t.box_lo[0]; };
        int64_t bits = 0;
        for (size_t i = first; i < pending_.size(); ++i) {
            const auto& t = pending_[i];
            if (!known(t)) continue;
            int64_t n = 1;
            for (int a = 0; a < 3; ++a) n *= t.box_hi[a] - t.box_lo[a] + 1;
            bits += n;
        }
        if (bits / 8 > static_cast<int64_t>(image->labels.size() * sizeof(int32_t))) return;
        auto frame = std::make_shared<engine::LabelImage>();
        frame->frame = image->frame;
        frame->source = image->source;
        for (size_t i = first; i < pending_.size(); ++i) {
            auto& t = pending_[i];
            if (t.image != image) continue;
            if (t.error.empty()) {  // a task with an error fails at "load", without its voxels
                if (!known(t)) continue;
                stages::LabelBox box;
                box.lo = t.box_lo;
                box.hi = t.box_hi;
                t.box_voxels = stages::crop_label(*image, t.label, box);
            }
            t.image = frame;
        }
    }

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

/// Rough peak bytes of one object, from its voxel box (DESIGN §3's bounded memory): the cropped
/// masks (~16 bytes per voxel of the box with its margin) and the surface's arrays and solver
/// state, ~2 KiB per vertex (README, optimizer memory), with at most one vertex per boundary
/// face of the box's voxels: 2 × the faces of the box's surface as a guess for a compact object.
int64_t estimate_bytes(const engine::ObjectTask& task) {
    if (!task.image) return 0;
    std::array<double, 3> n{};
    for (int a = 0; a < 3; ++a)
        n[a] = task.box_hi[a] >= task.box_lo[a]
                   ? static_cast<double>(task.box_hi[a] - task.box_lo[a] + 3)
                   : static_cast<double>(task.image->frame.size[a] + 2);
    const double voxels = n[0] * n[1] * n[2];
    const double vertices = 4.0 * (n[0] * n[1] + n[1] * n[2] + n[0] * n[2]);
    return static_cast<int64_t>(16.0 * voxels + 2048.0 * vertices);
}

/// The config without its [run] section: what decides the results (the config hash).
engine::Config results_config(engine::Config config) {
    config.run = engine::Config::Run{};
    return config;
}

std::string host_name() {
    char buffer[256] = {0};
    if (gethostname(buffer, sizeof buffer - 1) != 0) return "";
    return buffer;
}

}  // namespace

int run_command(const RunRequest& request) {
    RunCounts* counts = request.counts;
    // A failure of the whole run: printed, or (request.counts) kept for the caller to raise.
    auto fail = [&](std::exception_ptr e, const std::string& message) {
        if (counts != nullptr) counts->error = std::move(e);
        else std::fprintf(stderr, "voxsphere: %s\n", message.c_str());
        return kExitError;
    };
    std::vector<InputFile> files;
    std::string store_path;
    try {
        files = expand_inputs(request.inputs);
        store_path = io::make_experiment_path(request.store, request.experiment);
    } catch (const std::exception& e) {
        return fail(std::current_exception(), e.what());
    }
    if (files.empty()) {
        const engine::InvalidInput e("no input images found");
        return fail(std::make_exception_ptr(e), e.what());
    }
    if (counts != nullptr) counts->store = store_path;
    const Mpi& mpi = request.mpi != nullptr ? *request.mpi : Mpi::none();
    const std::string toml = engine::to_toml(request.config);
    const std::string hash = io::config_hash(engine::to_toml(results_config(request.config)));
    const bool durable = request.config.run.fsync;
    Progress progress(request.config.run.progress, request.quiet || mpi.rank() != 0);
    engine::RunSummary summary;
    int64_t skipped = 0, skipped_failed = 0;
    std::string error;
    std::exception_ptr error_ptr;
    std::unique_ptr<io::StoreLock> lock;  // rank 0 holds it from preparing to merging
    std::unique_ptr<io::RunStore> store;
    try {
        // Rank 0 creates the store or compacts what an interrupted run left; the others wait.
        if (mpi.rank() == 0) {
            try {
                lock = std::make_unique<io::StoreLock>(store_path);
                io::prepare_store(store_path, toml, hash, request.overwrite, durable);
            } catch (...) {
                // The other ranks learn of the failure; this rank's own error is rethrown.
                static_cast<void>(mpi.barrier_or_abort(false));
                throw;
            }
        }
        if (!mpi.barrier_or_abort(true))
            throw engine::IoError(store_path + ": rank 0 could not prepare the store");
        store = std::make_unique<io::RunStore>(store_path, toml, hash, durable, mpi.rank() == 0);
        TaskSource source(std::move(files), request.config, progress, store->finished(),
                          store->failed(), mpi.rank(), mpi.size());
        const std::string host = host_name();
        engine::RunCallbacks callbacks;
        callbacks.next = [&] { return source.next(); };
        callbacks.process = [&](const engine::ObjectTask& task, engine::ObjectRecord& record) {
            stages::LabelBox box;
            box.lo = task.box_lo;
            box.hi = task.box_hi;
            box.selected = task.box_voxels;
            const bool known = task.box_hi[0] >= task.box_lo[0];
            stages::run_pipeline(*task.image, task.label, request.config, record,
                                 known ? &box : nullptr);
        };
        callbacks.write = [&](engine::ObjectRecord& record) {
            record.rank = mpi.rank();
            record.host = host;
            store->commit(record, record.sequence);
            progress.object_finished(record.id, record.status == engine::ObjectStatus::done,
                                     record.failed_stage + ": " + record.reason);
        };
        if (request.config.run.memory_limit_mib > 0) callbacks.estimate_bytes = estimate_bytes;
        engine::RunOptions options;
        options.threads = request.config.run.threads;
        options.max_in_flight = request.config.run.max_in_flight;
        options.memory_limit_bytes = request.config.run.memory_limit_mib * 1024 * 1024;
        try {
            summary = engine::run_objects(callbacks, options);
        } catch (const std::exception& e) {
            error = e.what();
            error_ptr = std::current_exception();
        }
        skipped = source.skipped();
        skipped_failed = source.skipped_failed();
    } catch (const std::exception& e) {
        error = e.what();
        error_ptr = std::current_exception();
    }
    progress.finish();
    // Every rank's objects are committed (or its run failed) before rank 0 merges the parts.
    const bool all_ok = mpi.all_true(error.empty());
    if (counts != nullptr) {
        counts->done = summary.done;
        counts->failed = summary.failed;
        counts->skipped = skipped;
        counts->skipped_failed = skipped_failed;
        counts->seconds = summary.seconds;
    }
    if (!error.empty() && counts != nullptr) return fail(error_ptr, error);
    if (!error.empty()) {
        std::fprintf(stderr, "voxsphere: %s\n", error.c_str());
        if (store != nullptr && store->committed() + skipped > 0)
            std::fprintf(stderr, "voxsphere: %s: the objects finished so far are kept; run the "
                                 "same command again to complete the store\n",
                         store_path.c_str());
        return kExitError;
    }
    if (!all_ok) return kExitError;  // another rank reported its error
    // The last collective before rank 0 merges alone (a failed merge must not leave the other
    // ranks waiting).
    const int64_t done = mpi.sum(summary.done), failed = mpi.sum(summary.failed),
                  skipped_all = mpi.sum(skipped), skipped_failed_all = mpi.sum(skipped_failed);
    // The exit code speaks of every object of the inputs, those a resumed run skipped included.
    const int64_t failed_total = failed + skipped_failed_all,
                  done_total = done + skipped_all - skipped_failed_all;
    if (mpi.rank() != 0) return failed_total > 0 ? kExitObjectsFailed : kExitOk;
    try {
        store->finish();
    } catch (const std::exception& e) {
        if (counts != nullptr) return fail(std::current_exception(), e.what());
        std::fprintf(stderr, "voxsphere: %s (the objects are kept in %s; run again to merge "
                             "them)\n",
                     e.what(), io::parts_folder(store_path).c_str());
        return kExitError;
    }
    if (!request.quiet) {
        std::fprintf(stderr, "voxsphere: %lld done, %lld failed", static_cast<long long>(done),
                     static_cast<long long>(failed));
        if (skipped_all > 0)
            std::fprintf(stderr, ", %lld already in the store (%lld of them failed)",
                         static_cast<long long>(skipped_all),
                         static_cast<long long>(skipped_failed_all));
        if (mpi.size() > 1) std::fprintf(stderr, " by %d ranks", mpi.size());
        std::fprintf(stderr, " in %.2f s -> %s\n", summary.seconds, store_path.c_str());
    }
    if (done_total == 0 && failed_total > 0) {
        // Also under --quiet: a run that failed as a whole says so in one line.
        if (request.quiet && counts == nullptr)
            std::fprintf(stderr, "voxsphere: %s: every object failed (%lld); see voxsphere "
                                 "inspect %s\n",
                         store_path.c_str(), static_cast<long long>(failed_total),
                         store_path.c_str());
        return kExitError;
    }
    return failed_total > 0 ? kExitObjectsFailed : kExitOk;
}

int compact_command(const std::string& store, bool quiet) {
    try {
        const io::StoreLock lock(store);
        const int64_t added = io::compact_store(store, /*durable=*/true);
        if (!quiet)
            std::fprintf(stderr, "voxsphere: %s: %lld objects merged\n", store.c_str(),
                         static_cast<long long>(added));
    } catch (const std::exception& e) {
        std::fprintf(stderr, "voxsphere: %s\n", e.what());
        return kExitError;
    }
    return kExitOk;
}

int generate_command(const std::string& dir, int64_t count, uint64_t seed, double min_vertices,
                     double max_vertices, bool quiet) {
    namespace fs = std::filesystem;
    try {
        if (!(min_vertices >= 50 && max_vertices >= min_vertices))
            throw engine::InvalidInput("--vertex-range: need 50 <= LO <= HI");
        const fs::path folder = fs::path(dir) / "generated";
        fs::create_directories(folder);
        const std::string manifest = (folder / "manifest.csv").string();
        std::FILE* out = std::fopen(manifest.c_str(), "w");
        if (out == nullptr) throw engine::IoError(manifest + ": cannot write");
        std::fprintf(out, "path,id,label,shape\n");
        for (int64_t i = 0; i < count; ++i) {
            std::string shape;
            const engine::Phantom p = engine::generated_phantom(i, seed, shape, min_vertices, max_vertices);
            io::write_label_image(p.image, (folder / (p.id + ".nii.gz")).string());
            std::fprintf(out, "%s.nii.gz,%s,1,%s\n", p.id.c_str(), p.id.c_str(), shape.c_str());
        }
        if (std::fclose(out) != 0) throw engine::IoError(manifest + ": write failed");
        if (!quiet)
            std::fprintf(stderr, "voxsphere: %lld phantoms -> %s\n",
                         static_cast<long long>(count), manifest.c_str());
    } catch (const std::exception& e) {
        std::fprintf(stderr, "voxsphere: demo --generate: %s\n", e.what());
        return kExitError;
    }
    return kExitOk;
}

int demo_command(const std::string& dir, engine::Config config, bool quiet, bool stress,
                 bool report) {
    namespace fs = std::filesystem;
    RunRequest request;
    try {
        fs::create_directories(fs::path(dir) / "phantoms");
        for (const auto& phantom :
             stress ? engine::stress_phantoms() : engine::demo_phantoms()) {
            const std::string path = (fs::path(dir) / "phantoms" / (phantom.id + ".nii.gz")).string();
            io::write_label_image(phantom.image, path);
            request.inputs.push_back(path);
        }
    } catch (const std::exception& e) {
        std::fprintf(stderr, "voxsphere: demo: %s\n", e.what());
        return kExitError;
    }
    request.store = (fs::path(dir) / "demo.h5").string();
    request.config = std::move(config);
    request.overwrite = true;
    request.quiet = quiet;
    const int code = run_command(request);
    if (code == kExitError) return code;
    print_metrics_table(request.store);
    std::printf("store: %s\n", request.store.c_str());
    if (report) {
        ReportRequest r;
        r.store = request.store;
        r.out_dir = (fs::path(dir) / "report").string();
        r.quiet = quiet;
        std::fflush(stdout);
        // The store is whole either way: a report that cannot be drawn (say, matplotlib is
        // missing) is reported on stderr but does not change the demo's exit code.
        if (report_command(r) != kExitOk)
            std::fprintf(stderr, "voxsphere: demo: no report (see above); the store is %s\n",
                         request.store.c_str());
    }
    return code;
}

}  // namespace voxsphere::apps
