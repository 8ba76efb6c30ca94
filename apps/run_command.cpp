#include <algorithm>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <memory>
#include <set>

#include "apps/commands.h"
#include "apps/inputs.h"
#include "apps/progress.h"
#include "engine/errors.h"
#include "engine/phantoms.h"
#include "engine/run_graph.h"
#include "io/image_io.h"
#include "io/store.h"
#include "stages/extract.h"
#include "stages/pipeline.h"

namespace voxsphere::apps {

namespace {

/// Produces the object tasks: one file at a time is read; a label map gives one task per label.
class TaskSource {
public:
    TaskSource(std::vector<InputFile> files, const engine::Config& config, Progress& progress)
        : files_(std::move(files)), config_(config), progress_(progress) {}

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

private:
    void add(engine::ObjectTask task) {
        if (!ids_.insert(task.id).second && task.error.empty())
            task.error = "duplicate object id '" + task.id + "' (ids must be unique in a run)";
        pending_.push_back(std::move(task));
    }

    void load(const InputFile& file) {
        const std::string stem = file.id.empty() ? io::file_stem(file.path) : file.id;
        std::shared_ptr<engine::LabelImage> image;
        try {
            io::ReadOptions ro;
            ro.max_voxels = config_.input.max_voxels;
            image = std::make_shared<engine::LabelImage>(io::read_label_image(file.path, ro));
        } catch (const std::exception& e) {
            add({nullptr, 0, stem, file.path, e.what()});
            return;
        }
        const auto counts = stages::label_boxes(*image);
        auto id_for = [&](int64_t label, bool label_map) {
            return label_map ? stem + "_label" + std::to_string(label) : stem;
        };
        if (config_.input.binary) {
            if (counts.empty()) {
                add({nullptr, 0, stem, file.path, file.path + ": empty mask"});
                return;
            }
            engine::ObjectTask task{image, 0, stem, file.path, ""};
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
            add({nullptr, 0, stem, file.path, file.path + ": empty mask (no non-zero voxel)"});
            return;
        }
        for (int64_t label : wanted) {
            const auto where = std::find_if(counts.begin(), counts.end(),
                                            [&](const auto& c) { return c.label == label; });
            engine::ObjectTask task{image, label, id_for(label, label_map), file.path, ""};
            if (where == counts.end()) {
                task.error = file.path + ": label " + std::to_string(label) + ": empty mask";
            } else {
                task.box_lo = where->lo;
                task.box_hi = where->hi;
            }
            add(std::move(task));
        }
    }

    std::vector<InputFile> files_;
    const engine::Config& config_;
    Progress& progress_;
    size_t file_ = 0;
    int64_t emitted_ = 0;
    std::deque<engine::ObjectTask> pending_;
    std::set<std::string> ids_;
};

}  // namespace

int run_command(const RunRequest& request) {
    std::vector<InputFile> files;
    try {
        files = expand_inputs(request.inputs);
    } catch (const std::exception& e) {
        std::fprintf(stderr, "voxsphere: %s\n", e.what());
        return kExitError;
    }
    if (files.empty()) {
        std::fprintf(stderr, "voxsphere: no input images found\n");
        return kExitError;
    }
    Progress progress(request.config.run.progress, request.quiet);
    engine::RunSummary summary;
    try {
        io::StoreWriter store(request.store, engine::to_toml(request.config), request.overwrite);
        TaskSource source(std::move(files), request.config, progress);
        engine::RunCallbacks callbacks;
        callbacks.next = [&] { return source.next(); };
        callbacks.process = [&](const engine::ObjectTask& task, engine::ObjectRecord& record) {
            stages::LabelBox box;
            box.lo = task.box_lo;
            box.hi = task.box_hi;
            const bool known = task.box_hi[0] >= task.box_lo[0];
            stages::run_pipeline(*task.image, task.label, request.config, record,
                                 known ? &box : nullptr);
        };
        callbacks.write = [&](const engine::ObjectRecord& record) {
            store.append(record);
            progress.object_finished(record.id, record.status == engine::ObjectStatus::done,
                                     record.failed_stage + ": " + record.reason);
        };
        engine::RunOptions options;
        options.threads = request.config.run.threads;
        options.max_in_flight = request.config.run.max_in_flight;
        summary = engine::run_objects(callbacks, options);
        store.close();
    } catch (const std::exception& e) {
        progress.finish();
        std::fprintf(stderr, "voxsphere: %s\n", e.what());
        return kExitError;
    }
    progress.finish();
    if (!request.quiet)
        std::fprintf(stderr, "voxsphere: %lld done, %lld failed in %.2f s -> %s\n",
                     static_cast<long long>(summary.done), static_cast<long long>(summary.failed),
                     summary.seconds, request.store.c_str());
    if (summary.done == 0 && summary.failed > 0) return kExitError;
    return summary.failed > 0 ? kExitObjectsFailed : kExitOk;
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
