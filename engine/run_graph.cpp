#include "engine/run_graph.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <exception>
#include <mutex>
#include <oneapi/tbb/flow_graph.h>
#include <oneapi/tbb/global_control.h>
#include <oneapi/tbb/info.h>
#include <oneapi/tbb/task_arena.h>

namespace voxsphere::engine {

namespace {

struct Message {
    size_t sequence = 0;
    std::shared_ptr<ObjectTask> task;
    std::shared_ptr<ObjectRecord> record;
};

/// The memory budget of RunOptions::memory_limit_bytes. A waiting object blocks its worker
/// thread; the holders it waits for run on other threads (process bodies are isolated, so no
/// holder's thread can be waiting inside another object's body), hence no deadlock.
class MemoryBudget {
public:
    explicit MemoryBudget(int64_t limit) : limit_(limit) {}
    int64_t acquire(int64_t bytes) {
        if (limit_ <= 0) return 0;
        bytes = std::clamp<int64_t>(bytes, 0, limit_);
        std::unique_lock lock(mutex_);
        freed_.wait(lock, [&] { return used_ == 0 || used_ + bytes <= limit_; });
        used_ += bytes;
        return bytes;
    }
    void release(int64_t bytes) {
        if (limit_ <= 0) return;
        {
            std::lock_guard lock(mutex_);
            used_ -= bytes;
        }
        freed_.notify_all();
    }

private:
    int64_t limit_;
    int64_t used_ = 0;
    std::mutex mutex_;
    std::condition_variable freed_;
};

}  // namespace

RunSummary run_objects(const RunCallbacks& callbacks, const RunOptions& options) {
    namespace flow = oneapi::tbb::flow;
    const int threads =
        options.threads > 0 ? options.threads : oneapi::tbb::info::default_concurrency();
    oneapi::tbb::global_control parallelism(oneapi::tbb::global_control::max_allowed_parallelism,
                                            static_cast<size_t>(threads));
    const size_t in_flight = options.max_in_flight > 0 ? static_cast<size_t>(options.max_in_flight)
                                                       : static_cast<size_t>(2 * threads);
    const auto start = std::chrono::steady_clock::now();

    std::atomic<bool> stop{false};
    std::exception_ptr failure;
    std::mutex failure_mutex;
    auto remember = [&](std::exception_ptr e) {
        std::lock_guard lock(failure_mutex);
        if (!failure) failure = e;
        stop = true;
    };
    RunSummary summary;
    size_t sequence = 0;
    // The source and writer nodes run their bodies one at a time, though not always on the same
    // thread; TBB orders them inside libtbb.so, where ThreadSanitizer cannot see it (Debian's
    // oneTBB is not built with it). These locks make the order visible to it and cost one
    // uncontended lock per object.
    std::mutex source_mutex, writer_mutex;
    MemoryBudget budget(callbacks.estimate_bytes ? options.memory_limit_bytes : 0);

    flow::graph g;
    flow::input_node<Message> source(g, [&](oneapi::tbb::flow_control& fc) -> Message {
        std::lock_guard lock(source_mutex);
        if (stop) {
            fc.stop();
            return {};
        }
        try {
            auto task = callbacks.next();
            if (!task) {
                fc.stop();
                return {};
            }
            return Message{sequence++, std::make_shared<ObjectTask>(std::move(*task)), nullptr};
        } catch (...) {
            remember(std::current_exception());
            fc.stop();
            return {};
        }
    });
    flow::limiter_node<Message> limiter(g, in_flight);
    flow::function_node<Message, Message> process(
        g, flow::unlimited, [&](Message m) -> Message {
            auto record = std::make_shared<ObjectRecord>();
            record->id = m.task->id;
            record->source = m.task->source;
            record->label = m.task->label;
            record->sequence = m.task->sequence;
            record->metadata = m.task->metadata;
            if (!m.task->error.empty()) {
                record->status = ObjectStatus::failed;
                record->failed_stage = "load";
                record->reason = m.task->error;
            } else if (!stop) {
                const int64_t held =
                    budget.acquire(callbacks.estimate_bytes ? callbacks.estimate_bytes(*m.task) : 0);
                try {
                    oneapi::tbb::this_task_arena::isolate(
                        [&] { callbacks.process(*m.task, *record); });
                    record->status = ObjectStatus::done;
                } catch (const std::exception& e) {
                    record->status = ObjectStatus::failed;
                    record->reason = e.what();
                } catch (...) {
                    record->status = ObjectStatus::failed;
                    record->reason = "unknown error";
                }
                budget.release(held);
            }
            m.task.reset();  // releases the image once its last object is processed
            m.record = std::move(record);
            return m;
        });
    flow::sequencer_node<Message> order(g, [](const Message& m) { return m.sequence; });
    flow::function_node<Message, flow::continue_msg> writer(
        g, flow::serial, [&](const Message& m) {
            std::lock_guard lock(writer_mutex);
            if (!stop && m.record->status != ObjectStatus::pending) {
                try {
                    callbacks.write(*m.record);
                    if (m.record->status == ObjectStatus::done) ++summary.done;
                    else ++summary.failed;
                } catch (...) {
                    remember(std::current_exception());
                }
            }
            return flow::continue_msg{};
        });

    flow::make_edge(source, limiter);
    flow::make_edge(limiter, process);
    flow::make_edge(process, order);
    flow::make_edge(order, writer);
    flow::make_edge(writer, limiter.decrementer());
    source.activate();
    g.wait_for_all();

    std::scoped_lock lock(source_mutex, writer_mutex, failure_mutex);
    summary.seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (failure) std::rethrow_exception(failure);
    return summary;
}

}  // namespace voxsphere::engine
