#include "apps/task_source.h"

#include <unistd.h>

#include <algorithm>
#include <array>

#include "io/image_io.h"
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

}  // namespace

void TaskSource::add(engine::ObjectTask task) {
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

void TaskSource::skip(const std::string& id) {
    ++skipped_;
    if (failed_.count(id) != 0) ++skipped_failed_;
}

void TaskSource::load(const InputFile& file) {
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

void TaskSource::add_objects(const InputFile& file, const std::string& stem,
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

void TaskSource::crop_tasks(const std::shared_ptr<engine::LabelImage>& image, size_t first) {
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

void process_task(const engine::ObjectTask& task, const engine::Config& config,
                  engine::ObjectRecord& record) {
    stages::LabelBox box;
    box.lo = task.box_lo;
    box.hi = task.box_hi;
    box.selected = task.box_voxels;
    const bool known = task.box_hi[0] >= task.box_lo[0];
    stages::run_pipeline(*task.image, task.label, config, record, known ? &box : nullptr);
}

}  // namespace voxsphere::apps
