#include "apps/progress.h"

#include <cstdio>
#include <unistd.h>

namespace voxsphere::apps {

Progress::Progress(bool enabled, bool quiet)
    : enabled_(enabled && !quiet),
      quiet_(quiet),
      terminal_(isatty(STDERR_FILENO) != 0),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_) {}

void Progress::set_total(int64_t total, bool final_total) {
    total_ = total;
    total_final_ = final_total;
}

void Progress::object_finished(const std::string& id, bool ok, const std::string& reason) {
    ++done_;
    last_ = id;
    if (!ok) {
        ++failed_;
        if (!quiet_) {
            if (terminal_ && enabled_) std::fprintf(stderr, "\r\033[K");
            std::fprintf(stderr, "voxsphere: object %s failed: %s\n", id.c_str(), reason.c_str());
        }
    }
    draw(false);
}

void Progress::draw(bool force) {
    if (!enabled_) return;
    const auto now = std::chrono::steady_clock::now();
    const double elapsed = std::chrono::duration<double>(now - start_).count();
    const double since = std::chrono::duration<double>(now - last_draw_).count();
    const double rate = elapsed > 0 ? static_cast<double>(done_) / elapsed : 0.0;
    const std::string total = std::to_string(total_) + (total_final_ ? "" : "+");
    if (terminal_) {
        if (!force && since < 0.1) return;
        const int width = 30;
        const double fraction = total_ > 0 ? static_cast<double>(done_) / static_cast<double>(total_) : 0.0;
        const int filled = static_cast<int>(fraction * width);
        std::string bar(static_cast<size_t>(filled), '#');
        bar.resize(width, '.');
        const double eta = rate > 0 && total_final_ ? static_cast<double>(total_ - done_) / rate : 0.0;
        std::fprintf(stderr, "\r\033[K[%s] %lld/%s objects, %lld failed, %.2f/s, ETA %.0f s%s%.40s",
                     bar.c_str(), static_cast<long long>(done_), total.c_str(),
                     static_cast<long long>(failed_), rate, eta, last_.empty() ? "" : ", last ",
                     last_.c_str());
    } else {
        if (!force && since < 2.0) return;
        std::fprintf(stderr, "progress: %lld/%s objects, %lld failed, %.2f objects/s%s%s\n",
                     static_cast<long long>(done_), total.c_str(),
                     static_cast<long long>(failed_), rate, last_.empty() ? "" : ", last ",
                     last_.c_str());
    }
    std::fflush(stderr);
    last_draw_ = now;
}

void Progress::finish() {
    if (!enabled_) return;
    draw(true);
    if (terminal_) std::fprintf(stderr, "\n");
}

}  // namespace voxsphere::apps
