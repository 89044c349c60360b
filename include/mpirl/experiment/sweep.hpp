// mpirl/experiment/sweep.hpp
// A sweep: every method of Settings::methods at every seed on one family's
// environment, run in parallel (Settings::jobs threads, one run each, each
// single-threaded, so the results equal running them one by one), with a
// progress line for the whole sweep, resumable from per-run checkpoints (a
// killed sweep restarted with the same settings continues and loses no
// finished run).
//
//   experiment::Settings s = experiment::family_defaults<MyFamily>();
//   s.methods = {"mpirl", "bc", "gail"};
//   s.out = "results/my_env";
//   experiment::run_sweep<MyFamily>(s);
//
// Per run (<out>/<method>/seed<k>/): curve.csv, diagnostics.csv,
// summary.json, config.json. Per sweep (<out>/): config.json, summary.md
// (mean +- std of the final success per method, the 100-episode final
// evaluations, MPIRL minus the next best method), curves.svg (success
// curves with std bands, as the paper's Figure 4), final.svg, and .png
// versions when gnuplot is on PATH.
#pragma once

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <system_error>
#include <thread>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/file.hpp"
#include "mpirl/eval/plot.hpp"
#include "mpirl/eval/progress.hpp"
#include "mpirl/experiment/family.hpp"
#include "mpirl/experiment/folder_lock.hpp"
#include "mpirl/experiment/gnuplot.hpp"
#include "mpirl/experiment/run.hpp"
#include "mpirl/experiment/settings.hpp"

namespace mpirl::experiment {

/// One method's results over its seeds.
struct MethodStats {
    std::vector<double> x, mean, std;
    double final_mean = 0, final_std = 0;
    int runs = 0;
    // the 100-episode evaluations (mean, std over the runs that have them)
    struct Pair {
        double mean = 0, std = 0;
        int n = 0;
        std::string per_seed;
    };
    Pair final_det, final_sto, start_det, start_sto;
};

inline MethodStats stats_of(const std::vector<const RunState*>& runs) {
    MethodStats st;
    st.runs = static_cast<int>(runs.size());
    if (runs.empty()) return st;
    std::size_t n = runs.front()->history.size();
    for (const auto* r : runs) n = std::min(n, r->history.size());
    for (std::size_t k = 0; k < n; ++k) {
        double m = 0, v = 0;
        for (const auto* r : runs) m += r->history[k].success_rate / double(runs.size());
        for (const auto* r : runs) v += std::pow(r->history[k].success_rate - m, 2) / double(runs.size());
        st.x.push_back(double(runs.front()->history[k].env_steps));
        st.mean.push_back(m);
        st.std.push_back(std::sqrt(v));
    }
    double m = 0, v = 0;
    for (const auto* r : runs) m += r->final_success / double(runs.size());
    for (const auto* r : runs) v += std::pow(r->final_success - m, 2) / double(runs.size());
    st.final_mean = m;
    st.final_std = std::sqrt(v);
    auto pair_of = [&](auto get) {
        MethodStats::Pair p;
        std::vector<double> xs;
        for (const auto* r : runs)
            if (auto x = get(*r)) {
                xs.push_back(*x);
                char b[16];
                std::snprintf(b, sizeof b, "%s%.0f", p.per_seed.empty() ? "" : " / ", 100 * *x);
                p.per_seed += b;
            }
        p.n = static_cast<int>(xs.size());
        if (xs.empty()) return p;
        for (double x : xs) p.mean += x / double(xs.size());
        for (double x : xs) p.std += std::pow(x - p.mean, 2) / double(xs.size());
        p.std = std::sqrt(p.std);
        return p;
    };
    using OptD = std::optional<double>;
    st.final_det = pair_of([](const RunState& r) { return r.final_eval ? OptD(r.final_eval->deterministic.success_rate) : OptD(); });
    st.final_sto = pair_of([](const RunState& r) { return r.final_eval ? OptD(r.final_eval->stochastic.success_rate) : OptD(); });
    st.start_det = pair_of([](const RunState& r) { return r.start_eval ? OptD(r.start_eval->deterministic.success_rate) : OptD(); });
    st.start_sto = pair_of([](const RunState& r) { return r.start_eval ? OptD(r.start_eval->stochastic.success_rate) : OptD(); });
    return st;
}

/// A sweep's plot title: the family's (EnvFamily::title, optional) or its name.
template <EnvFamily F>
std::string sweep_title(const Settings& s) {
    if constexpr (requires { F::title(s); })
        return F::title(s);
    else
        return std::string(F::name);
}

/// curves.png and final.png through gnuplot; returns the PNGs written.
inline std::vector<std::string> gnuplot_pngs(const std::filesystem::path& out, const std::vector<std::string>& methods,
                                      const std::map<std::string, MethodStats>& stats, const std::string& title,
                                      bool sqil_dashed) {
    std::ostringstream gp;
    gp << "set terminal pngcairo size 900,560 noenhanced\nset datafile separator ','\n";
    gp << "set output 'curves.png'\n";
    gp << "set title '" << title << "'\nset xlabel 'environment steps'\nset ylabel 'success rate'\n";
    gp << "set yrange [0:1]\nset key outside right\nset style fill transparent solid 0.2 noborder\n";
    gp << "plot ";
    bool first = true;
    int idx = 1;
    for (const auto& name : methods) {
        if (!stats.count(name)) continue;
        const MethodStats& st = stats.at(name);
        std::ostringstream d;
        for (std::size_t k = 0; k < st.x.size(); ++k) d << st.x[k] << ',' << st.mean[k] << ',' << st.std[k] << '\n';
        const std::string f = "curve_" + name + ".dat";  // method names are from a fixed list
        write_file_atomic(out / f, d.str());
        if (!first) gp << ", ";
        gp << "'" << f << "' using 1:($2-$3):($2+$3) with filledcurves lc " << idx << " notitle, '" << f
           << "' using 1:2 with lines lw 2 " << (name == "bc" || (name == "sqil" && sqil_dashed) ? "dt 2 " : "") << "lc " << idx << " title '" << name
           << "'";
        first = false;
        ++idx;
    }
    gp << "\nset output 'final.png'\nset style fill solid 0.7\nset boxwidth 0.6\n";
    gp << "set xtics rotate by -30\nunset xlabel\nset ylabel 'final success rate'\n";
    std::ostringstream bars;
    for (const auto& name : methods)
        if (stats.count(name)) bars << name << ',' << stats.at(name).final_mean << ',' << stats.at(name).final_std << '\n';
    write_file_atomic(out / "final.dat", bars.str());
    gp << "plot 'final.dat' using 0:2:xtic(1) with boxes notitle, '' using 0:2:3 with yerrorbars lc black pt 0 notitle\n";
    write_file_atomic(out / "plots.gp", gp.str());
    return run_gnuplot(out, "plots.gp", {"curves.png", "final.png"});
}

inline std::map<std::string, MethodStats> write_sweep_outputs(const Settings& s, const std::string& family_title, const std::vector<std::unique_ptr<RunState>>& runs,
                                                      double sweep_wall, std::vector<std::string>& pngs) {
    const std::filesystem::path out(s.out);
    std::map<std::string, MethodStats> stats;
    for (const auto& m : s.methods) {
        std::vector<const RunState*> mine;
        for (const auto& r : runs)
            if (r->method == m && r->status == 2) mine.push_back(r.get());
        if (mine.empty()) continue;
        MethodStats st = stats_of(mine);
        // An offline method (BC), or SQIL on its own shorter budget: its
        // converged success continues as a flat (dashed) line, as in the paper.
        if (!st.x.empty() && st.x.back() < double(s.steps)) {
            st.x.push_back(double(s.steps));
            st.mean.push_back(st.mean.back());
            st.std.push_back(st.std.back());
        }
        stats[m] = st;
    }
    const std::string title = family_title + ": success rate (mean +- std over seeds)";
    std::ostringstream md;
    md << "| method | final success (mean +- std) | seeds |\n|---|---:|---:|\n";
    for (const auto& m : s.methods) {
        auto it = stats.find(m);
        if (it == stats.end()) continue;
        char buf[160];
        std::snprintf(buf, sizeof buf, "| %s | %.1f%% +- %.1f%% | %d |\n", m.c_str(), 100 * it->second.final_mean,
                      100 * it->second.final_std, it->second.runs);
        md << buf;
    }
    bool any_final = false;
    for (const auto& [m, st] : stats) any_final = any_final || st.final_det.n > 0;
    if (any_final) {
        md << "\nFinal evaluation over " << s.final_eval_episodes
           << " fresh episodes (the same starts for every method of a seed): deterministic (mean action) and "
              "stochastic (sampled actions) policy, at the end and after stage 1.\n\n";
        md << "| method | final, deterministic | per seed | final, stochastic | stage 1, deterministic | "
              "stage 1, stochastic |\n|---|---:|---|---:|---:|---:|\n";
        auto cell = [](const MethodStats::Pair& p) {
            if (p.n == 0) return std::string("-");
            char b[64];
            std::snprintf(b, sizeof b, "%.1f%% +- %.1f%%", 100 * p.mean, 100 * p.std);
            return std::string(b);
        };
        for (const auto& m : s.methods) {
            auto it = stats.find(m);
            if (it == stats.end() || it->second.final_det.n == 0) continue;
            const MethodStats& st = it->second;
            md << "| " << m << " | " << cell(st.final_det) << " | " << st.final_det.per_seed << " | "
               << cell(st.final_sto) << " | " << cell(st.start_det) << " | " << cell(st.start_sto) << " |\n";
        }
    }
    if (stats.count("mpirl") && stats.size() > 1) {
        std::string best;
        double best_v = -1;
        for (const auto& [m, st] : stats)
            if (is_baseline(m) && st.final_mean > best_v) {
                best_v = st.final_mean;
                best = m;
            }
        if (!best.empty()) {
            char buf[200];
            std::snprintf(buf, sizeof buf, "\nMPIRL minus the next best method (%s): %+.1f points of final success.\n",
                          best.c_str(), 100 * (stats.at("mpirl").final_mean - best_v));
            md << buf;
        }
    }
    md << "\nSweep wall time: " << eval::format_duration(sweep_wall) << " (this invocation).\n";
    write_file_atomic(out / "summary.md", md.str());

    eval::LinePlot plot;
    plot.title = title;
    plot.x_label = "environment steps";
    plot.y_label = "success rate";
    plot.y_min = 0.0;
    plot.y_max = 1.0;
    eval::BarChart bars;
    bars.title = s.env + ": final success rate";
    bars.y_label = "success rate";
    bars.y_max = 1.0;
    bars.series_names = {"final success rate"};
    for (const auto& m : s.methods) {
        auto it = stats.find(m);
        if (it == stats.end()) continue;
        eval::PlotSeries ser;
        ser.name = m;
        ser.x = it->second.x;
        ser.y = it->second.mean;
        ser.band = it->second.std;
        ser.dashed = m == "bc" || (m == "sqil" && s.sqil_steps > 0 && s.sqil_steps < s.steps);
        plot.series.push_back(ser);
        bars.groups.push_back({m, {it->second.final_mean}, {it->second.final_std}});
    }
    eval::write_svg(out / "curves.svg", plot);
    eval::write_svg(out / "final.svg", bars);
    pngs.clear();
    if (have_gnuplot() && !stats.empty())  // nothing to plot when every run failed
        pngs = gnuplot_pngs(out, s.methods, stats, title, s.sqil_steps > 0 && s.sqil_steps < s.steps);
    return stats;
}

/// The runs --fresh-run names, checked against the sweep(s) before anything
/// runs; each sweep deletes the partial state of its own.
struct FreshRuns {
    std::set<std::string> names;
};

/// Deletes the partial state of the named runs of one sweep (checkpoint,
/// curve, diagnostics, temporaries) so they start over; a finished run is
/// refused (its results are kept).
inline void start_runs_over(const Settings& s, const std::string& prefix, const FreshRuns& fresh) {
    const std::filesystem::path out(s.out);
    for (const auto& m : s.methods)
        for (int k = 0; k < s.seeds; ++k) {
            const int seed = s.first_seed + k;
            const std::string name = prefix + m + "/seed" + std::to_string(seed);
            if (!fresh.names.count(name)) continue;
            RunState r;
            r.dir = out / m / ("seed" + std::to_string(seed));
            if (read_run_summary(r))
                throw InvalidArgument("--fresh-run " + name + ": that run is finished (" +
                                             (r.dir / "summary.json").string() +
                                             "); --fresh-run only restarts unfinished runs. To redo a finished run, "
                                             "delete its folder " + r.dir.string());
        }
    for (const auto& m : s.methods)
        for (int k = 0; k < s.seeds; ++k) {
            const int seed = s.first_seed + k;
            const std::string name = prefix + m + "/seed" + std::to_string(seed);
            if (!fresh.names.count(name)) continue;
            const std::filesystem::path dir = out / m / ("seed" + std::to_string(seed));
            std::string removed;
            std::error_code ec;
            if (std::filesystem::is_directory(dir, ec))
                for (const auto& e : std::filesystem::directory_iterator(dir)) {
                    const std::string f = e.path().filename().string();
                    const bool partial = f == "checkpoint.bin" || f == "curve.csv" || f == "diagnostics.csv" ||
                                         f == "summary.json" || (f.size() > 4 && f.compare(f.size() - 4, 4, ".tmp") == 0);
                    if (!partial) continue;
                    std::filesystem::remove(e.path());
                    removed += (removed.empty() ? "" : ", ") + f;
                }
            std::printf("--fresh-run %s: %s; it starts over\n", name.c_str(),
                        removed.empty() ? "nothing to delete" : ("deleted " + removed).c_str());
        }
}

/// The sweep's tasks in words; InvalidArgument on a bad task, pool or count.
template <EnvFamily F>
std::string describe_tasks(const Settings& s) {
    return resolve_tasks<F>(s, F::make(s)).describe;
}

/// One sweep (methods x seeds) into s.out; fills *stats_out with the
/// per-method results when given. Returns the exit status.
/// Runs are named "<prefix><method>/seed<k>" (the prefix: an analysis's
/// "<key>-<label>/"); `fresh` names the ones to start over.
template <EnvFamily F>
int run_sweep(const Settings& given, std::map<std::string, MethodStats>* stats_out = nullptr,
              const std::string& prefix = "", const FreshRuns& fresh = {}) {
    Settings s = given;
    s.env = std::string(F::name);
    if (s.jobs <= 0) s.jobs = static_cast<int>(std::clamp(std::thread::hardware_concurrency(), 1u, unsigned(kMaxJobs)));
    // Bad tasks and settings are reported before anything is written or run.
    const std::string task_line = describe_tasks<F>(s);
    check_configs<F>(s);

    const std::filesystem::path out(s.out);
    std::filesystem::create_directories(out);
    const FolderLock lock(out);  // before the settings check: one runner per folder
    // The config echo; a resumed sweep must be the same sweep.
    const Json cfg = settings_json(s);
    const std::filesystem::path cfg_path = out / "config.json";
    if (std::filesystem::exists(cfg_path)) {
        std::ifstream in(cfg_path);
        Json old;
        try {
            old = Json::parse(in);
        } catch (const std::exception&) {
        }
        if (!old.is_null() && !same_sweep(old, cfg))
            throw InvalidArgument("'" + s.out + "' holds a sweep with other settings (" + cfg_path.string() +
                                         "); use another --out");
    }
    write_file_atomic(cfg_path, cfg.dump(2) + "\n");
    start_runs_over(s, prefix, fresh);

    std::vector<std::unique_ptr<RunState>> runs;
    for (const auto& m : s.methods)
        for (int k = 0; k < s.seeds; ++k) {
            auto r = std::make_unique<RunState>();
            r->method = m;
            r->seed = s.first_seed + k;
            r->dir = out / m / ("seed" + std::to_string(r->seed));
            r->name = prefix + m + "/seed" + std::to_string(r->seed);
            std::filesystem::create_directories(r->dir);
            if (read_run_summary(*r)) {
                r->status = 2;
                r->steps = r->history.back().env_steps;
                r->latest = r->final_success;
            }
            Json rc = cfg;
            rc["method"] = m;
            rc["seed"] = r->seed;
            rc["steps"] = steps_of(s, m);
            if (r->status == 2 && std::filesystem::exists(r->dir / "config.json")) {
                Json old;
                try {
                    std::ifstream in(r->dir / "config.json");
                    old = Json::parse(in);
                } catch (const std::exception&) {
                }
                if (!old.is_null() && !same_sweep(old, rc))
                    throw InvalidArgument("'" + r->dir.string() + "' holds a finished run with other settings; "
                                                 "use another --out");
            }
            write_file_atomic(r->dir / "config.json", rc.dump(2) + "\n");
            runs.push_back(std::move(r));
        }
    Index already = 0;
    for (const auto& r : runs) already += r->status == 2;
    std::printf("%s: %zu runs (%ld finished before), %d in parallel, %ld env steps each -> %s\n", s.env.c_str(),
                runs.size(), static_cast<long>(already), s.jobs, static_cast<long>(s.steps), s.out.c_str());
    std::printf("target %s\n", task_line.c_str());

    const auto t0 = std::chrono::steady_clock::now();
    std::atomic<std::size_t> next{0};
    std::mutex err_mutex;
    auto worker = [&] {
        for (;;) {
            const std::size_t i = next++;
            if (i >= runs.size()) return;
            RunState& r = *runs[i];
            if (r.status == 2) continue;
            r.status = 1;
            try {
                run_one<F>(s, r);
                write_run_summary(r);
                r.status = 2;
            } catch (const std::exception& e) {
                std::lock_guard<std::mutex> lock(err_mutex);
                r.error = e.what();
                r.status = 3;
            } catch (...) {
                std::lock_guard<std::mutex> lock(err_mutex);
                r.error = "unknown error";
                r.status = 3;
            }
        }
    };
    // No more threads than runs to do; a thread that cannot be created
    // (std::system_error: the system's thread limit) is reported, and the
    // sweep goes on with the ones that were, or stops cleanly without any.
    const int to_do = static_cast<int>(runs.size() - static_cast<std::size_t>(already));
    const int want = std::min(s.jobs, to_do);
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
        std::fprintf(stderr, "started %zu of %d worker threads (%s); the sweep runs on %zu\n",
                     pool.size(), want, thread_error.c_str(), pool.size());
    }

    // Progress for the whole sweep.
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
        std::fprintf(stderr, "%sruns %ld/%zu done%s | %s steps/s | elapsed %s | ETA %s%s", final_line ? "\r" : "\r",
                     static_cast<long>(done_runs), runs.size(),
                     failed ? (" (" + std::to_string(failed) + " failed)").c_str() : "",
                     eval::format_count(rate).c_str(), eval::format_duration(el).c_str(),
                     eval::format_duration(eta).c_str(), active.c_str());
        std::fprintf(stderr, final_line ? "\n" : "\033[K");
        std::fflush(stderr);
    };
    for (;;) {
        bool all = true;
        for (const auto& r : runs) all = all && r->status >= 2;
        if (all) break;
        line(false);
        std::this_thread::sleep_for(std::chrono::milliseconds(1000));
    }
    for (auto& th : pool) th.join();
    line(true);
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

    int failed = 0;
    for (const auto& r : runs)
        if (r->status == 3) {
            ++failed;
            std::fprintf(stderr, "run %s failed: %s\n", r->name.c_str(), r->error.c_str());
        }
    std::vector<std::string> pngs;
    const auto stats = write_sweep_outputs(s, sweep_title<F>(s), runs, wall, pngs);
    if (stats_out) *stats_out = stats;
    std::printf("%s", [&] {
        std::ifstream in(out / "summary.md");
        std::stringstream b;
        b << in.rdbuf();
        return b.str();
    }().c_str());
    std::printf("wrote %s/{summary.md,curves.svg,final.svg%s} and per-run curve.csv, summary.json, config.json\n",
                s.out.c_str(), png_list(pngs).c_str());
    std::printf("wall time %s, peak memory %.0f MiB\n", eval::format_duration(wall).c_str(), eval::peak_rss_mib());
    return failed == 0 ? 0 : 2;
}

}  // namespace mpirl::experiment
