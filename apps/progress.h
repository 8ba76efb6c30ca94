#pragma once
#include <chrono>
#include <cstdint>
#include <string>

namespace voxsphere::apps {

/// Progress of a run on stderr: a bar (done/total, rate, ETA) on a terminal, plain lines
/// otherwise (at most one every two seconds, plus the last one), with the object finished last.
/// Silent when quiet.
class Progress {
public:
    Progress(bool enabled, bool quiet);
    void set_total(int64_t total, bool final_total);
    void object_finished(const std::string& id, bool ok, const std::string& reason);
    void finish();

private:
    void draw(bool force);
    bool enabled_, quiet_, terminal_;
    int64_t total_ = 0, done_ = 0, failed_ = 0;
    std::string last_;  ///< the id of the object finished last
    bool total_final_ = false;
    std::chrono::steady_clock::time_point start_, last_draw_;
};

}  // namespace voxsphere::apps
