#include "engine/run_graph.h"

#include <gtest/gtest.h>

#include <atomic>
#include <mutex>
#include <thread>

#include "engine/errors.h"

using namespace voxsphere::engine;

namespace {

struct Counter {
    int next = 0, total;
    explicit Counter(int n) : total(n) {}
    std::optional<ObjectTask> operator()() {
        if (next >= total) return std::nullopt;
        ObjectTask t;
        t.id = "obj" + std::to_string(next++);
        t.image = std::make_shared<LabelImage>();
        return t;
    }
};

}  // namespace

TEST(RunGraphTest, failures_become_records_and_order_is_kept) {
    for (int threads : {1, 2}) {
        Counter source(200);
        std::vector<std::string> written;
        std::vector<ObjectStatus> status;
        RunCallbacks cb;
        cb.next = [&] { return source(); };
        cb.process = [](const ObjectTask& t, ObjectRecord& r) {
            const int i = std::stoi(t.id.substr(3));
            // Uneven work so that objects finish out of order.
            std::this_thread::sleep_for(std::chrono::microseconds((i * 7919) % 300));
            if (i % 10 == 3) throw TopologyError("not genus 0 (test)");
            r.method = "harmonic";
        };
        cb.write = [&](const ObjectRecord& r) {
            written.push_back(r.id);
            status.push_back(r.status);
        };
        RunOptions o;
        o.threads = threads;
        o.max_in_flight = 4;
        const auto summary = run_objects(cb, o);
        EXPECT_EQ(summary.done, 180);
        EXPECT_EQ(summary.failed, 20);
        ASSERT_EQ(written.size(), 200u);
        for (int i = 0; i < 200; ++i) {
            EXPECT_EQ(written[i], "obj" + std::to_string(i));
            EXPECT_EQ(status[i], i % 10 == 3 ? ObjectStatus::failed : ObjectStatus::done);
        }
    }
}

TEST(RunGraphTest, objects_in_flight_are_bounded) {
    Counter source(100);
    std::atomic<int> in_flight{0}, peak{0};
    RunCallbacks cb;
    cb.next = [&] {
        auto t = source();
        if (t) {
            const int now = ++in_flight;
            int p = peak.load();
            while (now > p && !peak.compare_exchange_weak(p, now)) {}
        }
        return t;
    };
    cb.process = [](const ObjectTask&, ObjectRecord&) {
        std::this_thread::sleep_for(std::chrono::microseconds(200));
    };
    cb.write = [&](const ObjectRecord&) { --in_flight; };
    RunOptions o;
    o.threads = 2;
    o.max_in_flight = 3;
    run_objects(cb, o);
    EXPECT_LE(peak.load(), 3 + 1);  // the source may have produced one waiting at the limiter
}

TEST(RunGraphTest, load_errors_and_writer_failure) {
    Counter source(50);
    RunCallbacks cb;
    int writes = 0;
    cb.next = [&] {
        auto t = source();
        if (t && t->id == "obj2") t->error = "broken.nii.gz: truncated";
        return t;
    };
    cb.process = [](const ObjectTask&, ObjectRecord&) {};
    cb.write = [&](const ObjectRecord& r) {
        if (r.id == "obj2") {
            EXPECT_EQ(r.status, ObjectStatus::failed);
            EXPECT_EQ(r.failed_stage, "load");
            EXPECT_EQ(r.reason, "broken.nii.gz: truncated");
        }
        if (++writes == 10) throw IoError("store.h5: write failed (disk full?)");
    };
    try {
        run_objects(cb, {});
        FAIL() << "expected the writer's error";
    } catch (const IoError& e) {
        EXPECT_STREQ(e.what(), "store.h5: write failed (disk full?)");
    }
    EXPECT_EQ(writes, 10);  // nothing is written after the failure
}

TEST(RunGraphTest, memory_budget_bounds_the_objects_processed_at_once) {
    // Estimates of 40 units against budgets of 100, 40 and 10: at most 2, 1 and 1 objects at a
    // time (an object larger than the whole budget runs alone); without a budget, several.
    for (const auto& [budget, expected] :
         std::vector<std::pair<int64_t, int>>{{100, 2}, {40, 1}, {10, 1}, {0, 4}}) {
        Counter source(40);
        std::atomic<int> running{0}, peak{0};
        RunCallbacks cb;
        cb.next = [&] { return source(); };
        cb.process = [&](const ObjectTask&, ObjectRecord&) {
            const int now = ++running;
            int seen = peak.load();
            while (now > seen && !peak.compare_exchange_weak(seen, now)) {
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(5));
            --running;
        };
        cb.write = [](const ObjectRecord&) {};
        cb.estimate_bytes = [](const ObjectTask&) { return int64_t{40}; };
        RunOptions o;
        o.threads = 4;  // more workers than the budget admits
        o.max_in_flight = 8;
        o.memory_limit_bytes = budget;
        const auto summary = run_objects(cb, o);
        EXPECT_EQ(summary.done, 40) << budget;
        if (budget > 0) EXPECT_EQ(peak.load(), expected) << budget;
        else EXPECT_GE(peak.load(), 2);  // unbounded: the sleeps overlap
    }
}
