#pragma once
/// The object stream (DESIGN §3, STYLE "the graph is thin"): a TBB flow graph with a source, a
/// limiter bounding the objects in flight, a processing node of unlimited concurrency, a
/// sequencer restoring input order, and one serial writer — the only place results are written.
#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "engine/image.h"
#include "engine/object_record.h"

namespace voxsphere::engine {

/// One unit of work: an object of an image (shared between the labels of one file), or an
/// input that already failed (unreadable file): then `image` is null and `error` says why.
struct ObjectTask {
    /// The image, or only its frame and source (no labels) when `box_voxels` holds the object.
    std::shared_ptr<const LabelImage> image;
    int64_t label = 0;      ///< 0 = all non-zero voxels
    std::string id;
    std::string source;
    std::string error;      ///< non-empty: the object fails with this reason at stage "load"
    int64_t sequence = -1;  ///< copied to ObjectRecord::sequence
    std::string metadata;   ///< copied to ObjectRecord::metadata
    /// Bounding box of the object's voxels in the image (inclusive), when known; hi < lo: unknown.
    std::array<int64_t, 3> box_lo{0, 0, 0}, box_hi{-1, -1, -1};
    /// Empty, or the object's voxels in its box, one bit per voxel (stages::crop_label): then
    /// the task holds these instead of the image's labels.
    std::vector<uint64_t> box_voxels;
};

struct RunCallbacks {
    /// Next task, or nullopt when there are no more. Called from one thread at a time.
    std::function<std::optional<ObjectTask>()> next;
    /// Runs the pipeline; throws on failure (the engine turns it into a failure record).
    /// Called concurrently for different objects.
    std::function<void(const ObjectTask&, ObjectRecord&)> process;
    /// Writes one finished record (it may still fill in fields); called serially, in task
    /// order. A throw stops the run.
    std::function<void(ObjectRecord&)> write;
    /// Estimated peak bytes of processing a task (for RunOptions::memory_limit_bytes); empty:
    /// no memory budget.
    std::function<int64_t(const ObjectTask&)> estimate_bytes;
};

struct RunOptions {
    int32_t threads = 0;        ///< 0 = all cores
    int32_t max_in_flight = 0;  ///< 0 = 2 × threads
    /// Budget of the estimated bytes of the objects being processed at once (0 = none): an
    /// object waits until its estimate fits beside the others; one larger than the whole budget
    /// runs alone.
    int64_t memory_limit_bytes = 0;
};

struct RunSummary {
    int64_t done = 0;
    int64_t failed = 0;
    double seconds = 0.0;
};

/// Streams every task through process → write. `process` runs isolated (this_task_arena::
/// isolate): a thread waiting inside an object's parallel loop never picks up another object. One failing object never stops the run; a
/// throw from `write` (or from `next`) does: the graph drains and the exception is rethrown.
RunSummary run_objects(const RunCallbacks& callbacks, const RunOptions& options);

}  // namespace voxsphere::engine
