// mpirl/experiment/mpi.hpp
// Sweeps over the ranks of an MPI job: the optional part of the runner
// (CMake option MPIRL_WITH_MPI; it needs <mpi.h> and nothing else in the
// library includes it).
//
//   mpirun -np 8 run_experiment --env tabletop --methods mpirl,gail --seeds 4 --out /shared/fig4
//
// Rank 0 prepares the output folder (lock, config.json, --fresh-run, the
// runs finished before) and hands out the other runs one at a time, each to
// the next rank with a free thread, so a long run (SQIL) does not hold up
// the rest. Every rank, rank 0 included, runs up to --jobs runs at once on
// threads of its own, writing into the shared --out folder as the local
// runner does (atomic writes; a run killed midway resumes from its
// checkpoint when the same command runs again). Rank 0 writes the sweep's
// tables and plots once every run is in. A run depends on its seed and
// settings only, never on the rank that ran it. Only the main thread of a
// rank calls MPI (MPI_THREAD_FUNNELED).
#pragma once

#include <mpi.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <filesystem>
#include <future>
#include <sstream>
#include <string>
#include <system_error>
#include <thread>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/file.hpp"
#include "mpirl/experiment/executor.hpp"

namespace mpirl::experiment {

/// MPI for the lifetime of a program: MPI_Init_thread (funneled) on
/// construction, MPI_Finalize on destruction.
class MpiSession {
public:
    MpiSession(int& argc, char**& argv) {
        int provided = 0;
        MPI_Init_thread(&argc, &argv, MPI_THREAD_FUNNELED, &provided);
        if (provided < MPI_THREAD_FUNNELED) {
            MPI_Finalize();
            throw StateError("MPI: this MPI library does not support MPI_THREAD_FUNNELED, which the runner needs "
                             "(ranks run their runs on threads; only the main thread calls MPI)");
        }
        MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
        MPI_Comm_size(MPI_COMM_WORLD, &size_);
    }
    ~MpiSession() { MPI_Finalize(); }
    MpiSession(const MpiSession&) = delete;
    MpiSession& operator=(const MpiSession&) = delete;

    int rank() const { return rank_; }
    int size() const { return size_; }
    /// Ends every rank of the job (after an error that the others cannot see).
    [[noreturn]] static void abort(int code) {
        MPI_Abort(MPI_COMM_WORLD, code);
        std::_Exit(code);
    }

private:
    int rank_ = 0, size_ = 1;
};

/// This machine's host name (for messages naming who failed).
inline std::string host_name() {
    std::array<char, 256> h{};
    if (::gethostname(h.data(), h.size() - 1) != 0) return "unknown host";
    return h.data();
}

/// The runs of a sweep spread over the ranks of `comm` (see the file comment).
class MpiExecutor final : public Executor {
public:
    explicit MpiExecutor(MPI_Comm comm = MPI_COMM_WORLD) : comm_(comm) {
        MPI_Comm_rank(comm_, &rank_);
        MPI_Comm_size(comm_, &size_);
    }

    bool root() const override { return rank_ == 0; }
    int rank() const { return rank_; }
    int size() const { return size_; }

    /// The other ranks wait for rank 0's preparation; then every rank writes
    /// and removes a file in `out`, and if one cannot, rank 0 throws an
    /// IoError naming each rank, host and reason (the others return false).
    bool prepared(bool ok, const std::filesystem::path& out) override {
        int go = ok ? 1 : 0;
        MPI_Bcast(&go, 1, MPI_INT, 0, comm_);
        failure_shared_ = !go;
        if (!go) return false;
        const std::string host = host_name();
        std::string problem;
        try {
            const std::filesystem::path probe = out / (".write-check-" + host + "-" + std::to_string(rank_));
            write_file_atomic(probe, "mpirl\n");
            std::filesystem::remove(probe);
        } catch (const std::exception& e) {
            problem = "rank " + std::to_string(rank_) + " on host " + host + " cannot write to '" + out.string() +
                      "': " + e.what();
        }
        std::array<char, kMessage> mine{};
        problem.copy(mine.data(), mine.size() - 1);
        std::vector<char> all(root() ? kMessage * static_cast<std::size_t>(size_) : 1);
        MPI_Gather(mine.data(), kMessage, MPI_CHAR, all.data(), kMessage, MPI_CHAR, 0, comm_);
        std::string report;
        if (root())
            for (int r = 0; r < size_; ++r) {
                const char* m = all.data() + kMessage * static_cast<std::size_t>(r);
                if (*m) report += std::string(report.empty() ? "" : "; ") + std::string(m, strnlen(m, kMessage));
            }
        int bad = report.empty() ? 0 : 1;
        MPI_Bcast(&bad, 1, MPI_INT, 0, comm_);
        failure_shared_ = bad != 0;
        if (!bad) return true;
        if (root())
            throw IoError(report + " (every rank needs --out on a filesystem they share, writable by each)");
        return false;
    }

    void execute(RunList& runs, int jobs, const RunJob& job, const Settings&) override {
        jobs = std::max(jobs, 1);
        if (root())
            serve(runs, jobs, job);
        else
            work(runs, jobs, job);
    }

    std::string where() const override {
        return " on each of " + std::to_string(size_) + " MPI rank" + (size_ == 1 ? "" : "s");
    }

    /// True once prepared() has told every rank that the sweep stops: each
    /// rank then ends by MPI_Finalize with the others, where an MPI_Abort
    /// racing their MPI_Finalize can hang the job or crash mpiexec.
    bool failure_shared() const { return failure_shared_; }

private:
    static constexpr int kRequest = 1, kAssign = 2, kDone = 3;  // message tags
    static constexpr std::size_t kMessage = 1024;               // bytes of a write-check report

    struct Active {
        std::size_t index;
        std::future<void> done;
    };

    /// Starts run i on a thread of its own; a thread that cannot be made fails the run.
    static void start(RunList& runs, std::size_t i, const RunJob& job, std::vector<Active>& active) {
        RunState* r = runs[i].get();
        r->status = 1;
        try {
            active.push_back({i, std::async(std::launch::async, [&job, r] { job(*r); })});
        } catch (const std::system_error& e) {
            r->error = std::string("cannot start a thread for the run: ") + e.what();
            r->status = 3;
        }
    }

    /// Removes the finished runs of `active` and calls on_done(index) for each.
    template <class OnDone>
    static void reap(std::vector<Active>& active, OnDone&& on_done) {
        for (auto it = active.begin(); it != active.end();) {
            if (it->done.wait_for(std::chrono::seconds(0)) == std::future_status::ready) {
                it->done.get();
                const std::size_t i = it->index;
                it = active.erase(it);
                on_done(i);
            } else {
                ++it;
            }
        }
    }

    /// Rank 0: its own runs, the other ranks' requests and reports.
    void serve(RunList& runs, int jobs, const RunJob& job) {
        std::deque<std::size_t> queue;
        for (std::size_t i = 0; i < runs.size(); ++i)
            if (runs[i]->status == 0) queue.push_back(i);
        const std::size_t to_do = queue.size();
        std::size_t finished = 0, remote = 0;
        int stopped = 0;
        std::vector<Active> active;
        const std::string host = host_name();
        auto announce = [&](const RunState& r, int rank, const std::string& where) {
            ++finished;
            if (r.status == 2)
                std::fprintf(stderr, "[%zu/%zu] %s done on rank %d (%s): final %.0f%%\n", finished, to_do,
                             r.name.c_str(), rank, where.c_str(), 100.0 * r.final_success);
            else
                std::fprintf(stderr, "[%zu/%zu] %s failed on rank %d (%s)\n", finished, to_do, r.name.c_str(), rank,
                             where.c_str());
            std::fflush(stderr);
        };
        for (;;) {
            while (static_cast<int>(active.size()) < jobs && !queue.empty()) {
                const std::size_t i = queue.front();
                queue.pop_front();
                start(runs, i, job, active);
                if (runs[i]->status == 3) announce(*runs[i], 0, host);
            }
            int flag = 0;
            MPI_Status st;
            while (MPI_Iprobe(MPI_ANY_SOURCE, MPI_ANY_TAG, comm_, &flag, &st) == MPI_SUCCESS && flag) {
                if (st.MPI_TAG == kRequest) {
                    int ignored = 0;
                    MPI_Recv(&ignored, 1, MPI_INT, st.MPI_SOURCE, kRequest, comm_, MPI_STATUS_IGNORE);
                    long long give = -1;  // -1: no more runs, stop asking
                    if (!queue.empty()) {
                        give = static_cast<long long>(queue.front());
                        queue.pop_front();
                        runs[static_cast<std::size_t>(give)]->status = 1;
                        ++remote;
                    } else {
                        ++stopped;
                    }
                    MPI_Send(&give, 1, MPI_LONG_LONG, st.MPI_SOURCE, kAssign, comm_);
                } else if (st.MPI_TAG == kDone) {
                    int n = 0;
                    MPI_Get_count(&st, MPI_CHAR, &n);
                    std::string msg(static_cast<std::size_t>(std::max(n, 0)), '\0');
                    MPI_Recv(msg.data(), n, MPI_CHAR, st.MPI_SOURCE, kDone, comm_, MPI_STATUS_IGNORE);
                    // "<index> <status> <host>\n<error>"
                    std::istringstream head(msg.substr(0, msg.find('\n')));
                    std::size_t i = 0;
                    int status = 0;
                    std::string where;
                    head >> i >> status >> where;
                    const std::string error = msg.find('\n') == std::string::npos ? "" : msg.substr(msg.find('\n') + 1);
                    RunState& r = *runs.at(i);
                    if (status == 2 && read_run_summary(r)) {
                        r.steps = r.history.back().env_steps;
                        r.latest = r.final_success;
                        r.status = 2;
                    } else {
                        r.error = status == 2 ? "rank " + std::to_string(st.MPI_SOURCE) + " (" + where +
                                                    ") finished it, but rank 0 cannot read its summary.json in '" +
                                                    r.dir.string() + "' (is --out on a filesystem every rank shares?)"
                                              : error;
                        r.status = 3;
                    }
                    --remote;
                    announce(r, st.MPI_SOURCE, where);
                }
            }
            reap(active, [&](std::size_t i) { announce(*runs[i], 0, host); });
            if (queue.empty() && active.empty() && remote == 0 && stopped == size_ - 1) return;
            std::this_thread::sleep_for(std::chrono::milliseconds(10));
        }
    }

    /// Ranks 1..N-1: ask for a run whenever a thread is free, report each one done.
    void work(RunList& runs, int jobs, const RunJob& job) {
        std::vector<Active> active;
        bool stopped = false;
        const std::string host = host_name();
        auto report = [&](std::size_t i) {
            const RunState& r = *runs[i];
            const std::string msg = std::to_string(i) + " " + std::to_string(r.status.load()) + " " + host + "\n" + r.error;
            MPI_Send(msg.data(), static_cast<int>(msg.size()), MPI_CHAR, 0, kDone, comm_);
        };
        for (;;) {
            while (!stopped && static_cast<int>(active.size()) < jobs) {
                int ask = 0;
                MPI_Send(&ask, 1, MPI_INT, 0, kRequest, comm_);
                long long got = -1;
                MPI_Recv(&got, 1, MPI_LONG_LONG, 0, kAssign, comm_, MPI_STATUS_IGNORE);
                if (got < 0 || static_cast<std::size_t>(got) >= runs.size()) {
                    stopped = true;
                    break;
                }
                const auto i = static_cast<std::size_t>(got);
                start(runs, i, job, active);
                if (runs[i]->status == 3) report(i);
            }
            if (stopped && active.empty()) return;
            reap(active, report);
            std::this_thread::sleep_for(std::chrono::milliseconds(10));
        }
    }

    MPI_Comm comm_;
    int rank_ = 0, size_ = 1;
    bool failure_shared_ = false;
};

}  // namespace mpirl::experiment
