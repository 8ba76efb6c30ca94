#pragma once
// The clock of the opt-in time limit auto.time_budget (and of the stages' time_budget options it
// sets: OptimizeOptions, HierarchyMapOptions): CPU time of the calling thread.
// Every default limit counts work (iterations, rounds) instead, so that the same input, config
// and binary give the same store on any machine, under any load and at any --threads.
//
// Wall-clock budgets made results depend on the machine's load: the same object, mapped beside
// a test suite or niced under another run, got fewer optimizer iterations or rounds and ended
// with other figures (repaired HistThal-1mm labels failed with 2,461-14,317 flips when starved,
// and mapped when the machine was free). The CPU time of the thread that
// maps the object counts only the work done for it. With --threads 1 that is all the object's
// work; with more threads the stages' parallel loops also run on helpers, and the object's
// thread is busy (or waiting on them) for about the loop's wall time, so a budget is then about
// the wall time the object would take on a free machine. The reported stage seconds stay wall
// time.
//
// A std::chrono clock (the Clock requirements), so budgets use time_point and duration as with
// steady_clock. A time point of one thread means nothing on another: a budget is started and
// read by the thread that maps the object (run_graph's process runs one object on one thread).

#include <chrono>
#include <cstdint>
#include <ctime>

namespace voxsphere::engine {

struct BudgetClock {
    using duration = std::chrono::nanoseconds;
    using rep = duration::rep;
    using period = duration::period;
    using time_point = std::chrono::time_point<BudgetClock>;
    static constexpr bool is_steady = true;

    static time_point now() noexcept {
        timespec ts{};
        clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
        return time_point(duration(static_cast<int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec));
    }
};

/// Seconds on the BudgetClock since construction.
class BudgetTimer {
public:
    BudgetTimer() : start_(BudgetClock::now()) {}
    double seconds() const {
        return std::chrono::duration<double>(BudgetClock::now() - start_).count();
    }

private:
    BudgetClock::time_point start_;
};

}  // namespace voxsphere::engine
