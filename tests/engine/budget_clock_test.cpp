#include "engine/budget_clock.h"

#include <gtest/gtest.h>

#include <chrono>
#include <thread>

namespace voxsphere::engine {
namespace {

using Wall = std::chrono::steady_clock;

double wall_seconds(Wall::time_point since) {
    return std::chrono::duration<double>(Wall::now() - since).count();
}

// Busy work on this thread until its BudgetClock has advanced by `seconds` (or 30 s of wall
// time have passed: the test then fails instead of hanging).
double spin(double seconds) {
    const BudgetTimer timer;
    const auto start = Wall::now();
    volatile double sink = 0.0;
    while (timer.seconds() < seconds && wall_seconds(start) < 30.0)
        for (int i = 0; i < 10000; ++i) sink = sink + 1e-9 * i;
    return wall_seconds(start);
}

// The point of the clock (budgets independent of the machine's load): time the thread does not
// run does not count.
TEST(BudgetClockTest, a_sleeping_thread_spends_no_budget) {
    const BudgetTimer timer;
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    EXPECT_LT(timer.seconds(), 0.05);
}

TEST(BudgetClockTest, work_spends_budget_and_never_more_than_wall_time) {
    const BudgetTimer timer;
    const auto start = Wall::now();
    const double wall = spin(0.1);
    ASSERT_LT(wall, 30.0) << "the thread's CPU clock did not advance";
    const double cpu = timer.seconds();
    EXPECT_GE(cpu, 0.1);
    EXPECT_LE(cpu, wall_seconds(start) + 1e-3);  // one thread: CPU time <= wall time
}

TEST(BudgetClockTest, another_threads_work_is_not_counted) {
    const BudgetTimer timer;
    std::thread other([] { spin(0.2); });
    other.join();  // blocks: no CPU on this thread
    EXPECT_LT(timer.seconds(), 0.05);
}

TEST(BudgetClockTest, is_a_monotonic_chrono_clock) {
    const auto a = BudgetClock::now();
    spin(0.01);
    const auto b = BudgetClock::now();
    EXPECT_GT(b, a);
    EXPECT_GE(std::chrono::duration<double>(b - a).count(), 0.01);
}

}  // namespace
}  // namespace voxsphere::engine
