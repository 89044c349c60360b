// mpirl/experiment/executor.hpp
// Where a sweep's runs are executed. run_sweep (sweep.hpp) prepares the
// output folder, hands the runs to an Executor and writes the sweep's tables
// and plots once every run is in. LocalExecutor, the default, runs them on
// Settings::jobs threads of this process with a progress line;
// experiment/mpi.hpp's MpiExecutor spreads them over the ranks of an MPI job
// (each rank with its own jobs threads). A run depends on its seed and
// settings only, so where it ran never changes its files.
#pragma once

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <system_error>
#include <thread>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/eval/progress.hpp"
#include "mpirl/experiment/run.hpp"
#include "mpirl/experiment/settings.hpp"

namespace mpirl::experiment {

/// The runs of one sweep, in their fixed order (methods x seeds); every
/// process of a sweep builds the same list.
using RunList = std::vector<std::unique_ptr<RunState>>;

/// One run as an executor runs it (RunState::status: 2 done, 3 failed with
/// RunState::error); never throws.
using RunJob = std::function<void(RunState&)>;

class Executor {
public:
    virtual ~Executor() = default;
    /// Whether this process prepares the output folder (lock, config.json,
    /// --fresh-run) and writes the sweep's outputs. One process per sweep is.
    virtual bool root() const { return true; }
    /// Every process calls it once the root has prepared `out` (ok) or failed
    /// to; it returns whether to go on. An executor of several processes
    /// makes the others wait here for the root, and may check that each can
    /// write to `out` (throwing on the root the error that names who cannot).
    virtual bool prepared(bool ok, const std::filesystem::path& out) {
        (void)out;
        return ok;
    }
    /// Runs every run of status 0 with job, at most `jobs` at a time in this
    /// process, and returns once all are done (status 2 or 3 on the root).
    virtual void execute(RunList& runs, int jobs, const RunJob& job, const Settings& s) = 0;
    /// How the runs are spread, for the sweep's first line ("" for one process).
    virtual std::string where() const { return ""; }
};

/// The runs on `jobs` threads of this process, one run per thread at a time,
/// with a progress line for the whole sweep on stderr.
class LocalExecutor final : public Executor {
public:
    void execute(RunList& runs, int jobs, const RunJob& job, const Settings& s) override {
        const auto t0 = std::chrono::steady_clock::now();
        std::atomic<std::size_t> next{0};
        auto worker = [&] {
            for (;;) {
                const std::size_t i = next++;
                if (i >= runs.size()) return;
                if (runs[i]->status == 0) job(*runs[i]);
            }
        };
        // No more threads than runs to do; a thread that cannot be created
        // (std::system_error: the system's thread limit) is reported, and the
        // sweep goes on with the ones that were, or stops cleanly without any.
        const auto to_do = std::count_if(runs.begin(), runs.end(), [](const auto& r) { return r->status == 0; });
        const int want = static_cast<int>(std::min<std::ptrdiff_t>(jobs, to_do));
        std::vector<std::thread> pool;
        std::string thread_error;
        for (int k = 0; k < want; ++k) {
            try {
                pool.emplace_back(worker);
            } catch (const std::system_error& e) {
                thread_error = e.what();
                break;
            }
        }
        if (!thread_error.empty()) {
            if (pool.empty())
                throw StateError("cannot start a worker thread (" + thread_error + "); no run was started. "
                                 "Lower --jobs or free system resources, then run the same command again");
            std::fprintf(stderr, "started %zu of %d worker threads (%s); the sweep runs on %zu\n", pool.size(), want,
                         thread_error.c_str(), pool.size());
        }

        Index total = 0;
        for (const auto& r : runs) total += steps_of(s, r->method);
        const Index start_steps = [&] {
            Index sum = 0;
            for (const auto& r : runs) sum += r->status == 2 ? steps_of(s, r->method) : r->steps.load();
            return sum;
        }();
        auto line = [&](bool final_line) {
            Index done_steps = 0, done_runs = 0, failed = 0;
            std::string active;
            for (const auto& r : runs) {
                // a finished run counts in full (BC's budget is never stepped)
                done_steps += r->status == 2 ? steps_of(s, r->method) : std::min<Index>(r->steps, steps_of(s, r->method));
                done_runs += r->status == 2;
                failed += r->status == 3;
                if (r->status == 1) {
                    char buf[96];
                    std::snprintf(buf, sizeof buf, " | %s/s%d %s %.0f%%", r->method.c_str(), r->seed,
                                  eval::format_count(double(r->steps)).c_str(), 100.0 * std::max(0.0, r->latest.load()));
                    active += buf;
                }
            }
            const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            const double rate = el > 0 ? double(done_steps - start_steps) / el : 0.0;
            const double eta = rate > 0 ? double(total - done_steps) / rate : -1.0;
            std::fprintf(stderr, "\rruns %ld/%zu done%s | %s steps/s | elapsed %s | ETA %s%s",
                         static_cast<long>(done_runs), runs.size(),
                         failed ? (" (" + std::to_string(failed) + " failed)").c_str() : "",
                         eval::format_count(rate).c_str(), eval::format_duration(el).c_str(),
                         eval::format_duration(eta).c_str(), active.c_str());
            std::fprintf(stderr, final_line ? "\n" : "\033[K");
            std::fflush(stderr);
        };
        for (;;) {
            const bool all = std::all_of(runs.begin(), runs.end(), [](const auto& r) { return r->status >= 2; });
            if (all) break;
            line(false);
            std::this_thread::sleep_for(std::chrono::milliseconds(1000));
        }
        for (auto& th : pool) th.join();
        line(true);
    }
};

}  // namespace mpirl::experiment
