// mpirl/eval/progress.hpp
// Progress reporting for long runs (steps, steps/s, ETA, latest success) and
// the process's peak memory, as the examples and the experiment runner print.
#pragma once

#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <string>

#include "mpirl/core/types.hpp"

namespace mpirl::eval {

/// Human-readable duration: "42s", "3m07s", "1h02m".
inline std::string format_duration(double seconds) {
    if (!(seconds >= 0.0) || seconds > 1e8) return "--";
    const auto s = static_cast<long long>(seconds + 0.5);
    char buf[32];
    if (s < 60)
        std::snprintf(buf, sizeof buf, "%llds", s);
    else if (s < 3600)
        std::snprintf(buf, sizeof buf, "%lldm%02llds", s / 60, s % 60);
    else
        std::snprintf(buf, sizeof buf, "%lldh%02lldm", s / 3600, (s % 3600) / 60);
    return buf;
}

/// "12.3k", "1.50M".
inline std::string format_count(double n) {
    char buf[32];
    if (n >= 1e6)
        std::snprintf(buf, sizeof buf, "%.2fM", n / 1e6);
    else if (n >= 1e4)
        std::snprintf(buf, sizeof buf, "%.1fk", n / 1e3);
    else
        std::snprintf(buf, sizeof buf, "%.0f", n);
    return buf;
}

/// Peak resident set size of this process in MiB (getrusage's ru_maxrss).
inline double peak_rss_mib() {
    rusage u{};
    getrusage(RUSAGE_SELF, &u);
    return static_cast<double>(u.ru_maxrss) / 1024.0;  // Linux reports KiB
}

/// One status line, rewritten in place on a terminal ('\r') or printed as a
/// new line at most every `interval_s` seconds otherwise (logs, CI).
class ProgressLine {
public:
    explicit ProgressLine(Index total_steps, std::FILE* out = stderr, double interval_s = 2.0)
        : total_(total_steps), out_(out), interval_(interval_s), tty_(isatty(fileno(out)) != 0),
          start_(Clock::now()), last_print_(start_) {}

    /// Reports progress; prints if enough time has passed (or `force`).
    void update(Index steps, double latest_success = -1.0, bool force = false) {
        if (latest_success >= 0.0) success_ = latest_success;
        const auto now = Clock::now();
        const double since = std::chrono::duration<double>(now - last_print_).count();
        if (!force && since < (tty_ ? 0.25 : interval_)) return;
        last_print_ = now;
        std::fprintf(out_, tty_ ? "\r%s\033[K" : "%s\n", line(steps).c_str());
        std::fflush(out_);
    }

    /// Ends the line on a terminal.
    void finish(Index steps) {
        update(steps, -1.0, true);
        if (tty_) std::fputc('\n', out_);
    }

    double elapsed_s() const { return std::chrono::duration<double>(Clock::now() - start_).count(); }

    std::string line(Index steps) const {
        const double el = elapsed_s();
        const double rate = el > 0 ? static_cast<double>(steps) / el : 0.0;
        const double eta = rate > 0 ? static_cast<double>(total_ - steps) / rate : -1.0;
        char buf[256];
        std::snprintf(buf, sizeof buf, "steps %s/%s (%3.0f%%) | %s steps/s | elapsed %s | ETA %s", format_count(double(steps)).c_str(),
                      format_count(double(total_)).c_str(), total_ > 0 ? 100.0 * double(steps) / double(total_) : 0.0,
                      format_count(rate).c_str(), format_duration(el).c_str(), format_duration(eta).c_str());
        std::string s = buf;
        if (success_ >= 0.0) {
            std::snprintf(buf, sizeof buf, " | success %.0f%%", 100.0 * success_);
            s += buf;
        }
        return s;
    }

private:
    using Clock = std::chrono::steady_clock;
    Index total_;
    std::FILE* out_;
    double interval_;
    bool tty_;
    Clock::time_point start_, last_print_;
    double success_ = -1.0;
};

}  // namespace mpirl::eval
