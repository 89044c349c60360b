// mpirl/experiment/sweep.hpp
// A sweep: every method of Settings::methods at every seed on one family's
// environment, run in parallel (Settings::jobs threads, one run each, each
// single-threaded, so the results equal running them one by one; or spread
// over the ranks of an MPI job, executor.hpp and mpi.hpp), with a progress
// line for the whole sweep, resumable from per-run checkpoints (a killed
// sweep restarted with the same settings continues and loses no finished
// run).
//
//   experiment::Settings s = experiment::family_defaults<MyFamily>();
//   s.methods = {"mpirl", "bc", "gail"};
//   s.out = "results/my_env";
//   experiment::run_sweep<MyFamily>(s);
//
// Per run (<out>/<method>/seed<k>/): curve.csv, diagnostics.csv,
// summary.json, config.json. Per sweep (<out>/): config.json, summary.md
// (mean +- std of the final success per method, the 100-episode final
// evaluations, how each mean curve holds its start, MPIRL minus the next
// best method, and with Settings::reference_episodes the normalised score
// against a random policy and the expert), curves.svg (success
// curves with std bands, as the paper's Figure 4), final.svg, and .png
// versions when gnuplot is on PATH.
#pragma once

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <exception>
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
#include "mpirl/experiment/executor.hpp"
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
    Pair final_return;  // the final deterministic policy's mean return (per_seed unused)
};

/// The returns that set a sweep's normalised score, (return - random) /
/// (expert - random): the mean episode return of a uniform-random policy
/// (actions uniform in [-1, 1]^act_dim, the box every family's actions are
/// clipped to) and of the family's expert (EnvFamily::demos), each over
/// `episodes` episodes of the target task from fixed seeds of their own.
struct ReferenceReturns {
    Index episodes = 0;
    double random = 0, expert = 0;
    bool usable() const { return episodes > 0 && std::abs(expert - random) > 1e-9; }
    double normalised(double ret) const { return (ret - random) / (expert - random); }
};

template <EnvFamily F>
ReferenceReturns reference_returns(const Settings& s, Index episodes) {
    if (episodes <= 0) throw InvalidArgument("reference_returns: episodes must be > 0, got " + std::to_string(episodes));
    using Env = typename F::Env;
    using S = typename Env::Scalar;
    Env env = F::make(s);
    const Tasks tasks = resolve_tasks<F>(s, env);
    auto mean_return = [](const auto& episodes_of) {
        double sum = 0;
        for (const auto& d : episodes_of) sum += static_cast<double>(d.rewards().sum());
        return sum / static_cast<double>(episodes_of.size());
    };
    ReferenceReturns ref;
    ref.episodes = episodes;
    Rng expert_rng(0x4e0b'a5e1'0001ULL), random_rng(0x4e0b'a5e1'0002ULL);
    ref.expert = mean_return(F::demos(env, tasks.target, episodes, expert_rng).demos());
    if constexpr (MultiTaskEnvironment<Env>) env.set_task(tasks.target);
    auto uniform = [](const Env& e, const Vector<S>&, Rng& r) {
        Vector<S> a(e.act_dim());
        r.fill_uniform(a, -1, 1);
        return a;
    };
    ref.random = mean_return(data::collect(env, uniform, episodes, random_rng).demos);
    return ref;
}

/// reference_returns(), kept in <out>/reference.json and reused while the
/// episode count is the same.
template <EnvFamily F>
ReferenceReturns cached_reference_returns(const Settings& s) {
    const std::filesystem::path p = std::filesystem::path(s.out) / "reference.json";
    if (std::filesystem::exists(p)) {
        try {
            std::ifstream in(p);
            const Json j = Json::parse(in);
            if (j.at("episodes").get<Index>() == s.reference_episodes)
                return {s.reference_episodes, j.at("random_return").get<double>(), j.at("expert_return").get<double>()};
        } catch (const std::exception&) {
        }  // unreadable: computed again
    }
    const ReferenceReturns ref = reference_returns<F>(s, s.reference_episodes);
    Json j;
    j["episodes"] = ref.episodes;
    j["random_return"] = ref.random;
    j["expert_return"] = ref.expert;
    write_file_atomic(p, j.dump(2) + "\n");
    return ref;
}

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
    st.final_return = pair_of([](const RunState& r) { return r.final_eval ? OptD(r.final_eval->deterministic.mean_return) : OptD(); });
    return st;
}

/// How well a method's mean curve holds its start: the first point (the
/// stage-1 policy, before any fine-tuning), the lowest point at or after
/// `after` of the budget and its step, and the binomial standard error of
/// one point of the mean curve at the start's success rate, for points of
/// `episodes` episodes averaged over the method's runs. A fall of about two
/// standard errors is what evaluation noise alone gives over a dozen points;
/// more episodes per point (Settings::eval_episodes) measure a fall precisely.
struct CurveHold {
    bool valid = false;  // false: fewer than two points, or none after `after`
    double start = 0, lowest = 0, lowest_at = 0, point_se = 0;
};

inline CurveHold curve_hold(const MethodStats& st, double total_steps, int episodes, double after = 0.2) {
    if (!(total_steps > 0)) throw InvalidArgument("curve_hold: total_steps must be > 0, got " + std::to_string(total_steps));
    if (episodes <= 0) throw InvalidArgument("curve_hold: episodes must be > 0, got " + std::to_string(episodes));
    if (!(after >= 0 && after < 1)) throw InvalidArgument("curve_hold: after must be in [0, 1), got " + std::to_string(after));
    CurveHold h;
    if (st.mean.size() < 2 || st.runs < 1) return h;
    h.start = st.mean.front();
    for (std::size_t k = 1; k < st.mean.size(); ++k)
        if (st.x[k] >= after * total_steps && (!h.valid || st.mean[k] < h.lowest)) {
            h.valid = true;
            h.lowest = st.mean[k];
            h.lowest_at = st.x[k];
        }
    h.point_se = std::sqrt(h.start * (1 - h.start) / (double(episodes) * double(st.runs)));
    return h;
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
                                                      double sweep_wall, std::vector<std::string>& pngs,
                                                      const ReferenceReturns& ref = {}) {
    const std::filesystem::path out(s.out);
    std::map<std::string, MethodStats> stats;
    std::map<std::string, CurveHold> holds;  // of the measured points, before any flat continuation
    for (const auto& m : s.methods) {
        std::vector<const RunState*> mine;
        for (const auto& r : runs)
            if (r->method == m && r->status == 2) mine.push_back(r.get());
        if (mine.empty()) continue;
        MethodStats st = stats_of(mine);
        holds[m] = curve_hold(st, double(steps_of(s, m)), s.eval_episodes);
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
    bool any_hold = false;
    for (const auto& [m, h] : holds) any_hold = any_hold || h.valid;
    if (any_hold) {
        md << "\nHold of the mean curve: its first point (stage 1), its lowest point after the first 20% of the "
              "budget, and the fall between them. A point averages "
           << s.eval_episodes
           << " episodes per seed; its binomial standard error at the start's success is in the last column, and a "
              "fall of about two of them is what evaluation noise alone gives (more --eval-episodes measure a fall "
              "precisely).\n\n";
        md << "| method | start | lowest after 20% (at step) | fall | a point's standard error |\n"
              "|---|---:|---:|---:|---:|\n";
        for (const auto& m : s.methods) {
            if (!holds.count(m) || !holds.at(m).valid) continue;
            const CurveHold& h = holds.at(m);
            char buf[200];
            std::snprintf(buf, sizeof buf, "| %s | %.1f%% | %.1f%% (%.0f) | %.1f | %.1f |\n", m.c_str(), 100 * h.start,
                          100 * h.lowest, h.lowest_at, 100 * std::max(0.0, h.start - h.lowest), 100 * h.point_se);
            md << buf;
        }
    }
    if (ref.usable() && any_final) {
        char head[320];
        std::snprintf(head, sizeof head,
                      "\nNormalised score of the final deterministic policy, (return - random) / (expert - random), "
                      "with the mean returns of a uniform-random policy (%.2f) and of the expert (%.2f) over %ld "
                      "episodes each (reference.json):\n\n",
                      ref.random, ref.expert, static_cast<long>(ref.episodes));
        md << head << "| method | final return, deterministic | normalised score | per seed |\n|---|---:|---:|---|\n";
        for (const auto& m : s.methods) {
            if (!stats.count(m)) continue;
            std::vector<double> scores;
            for (const auto& r : runs)
                if (r->method == m && r->status == 2 && r->final_eval)
                    scores.push_back(ref.normalised(r->final_eval->deterministic.mean_return));
            if (scores.empty()) continue;
            double mean = 0, var = 0;
            for (double x : scores) mean += x / double(scores.size());
            for (double x : scores) var += (x - mean) * (x - mean) / double(scores.size());
            std::string per_seed;
            for (double x : scores) {
                char b[24];
                std::snprintf(b, sizeof b, "%s%.2f", per_seed.empty() ? "" : " / ", x);
                per_seed += b;
            }
            char buf[200];
            std::snprintf(buf, sizeof buf, "| %s | %.2f | %.2f +- %.2f | %s |\n", m.c_str(), stats.at(m).final_return.mean,
                          mean, std::sqrt(var), per_seed.c_str());
            md << buf;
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

/// The runs of a sweep in their fixed order (methods x seeds), named
/// "<prefix><method>/seed<k>", none read or written yet.
inline RunList run_list(const Settings& s, const std::string& prefix) {
    RunList runs;
    for (const auto& m : s.methods)
        for (int k = 0; k < s.seeds; ++k) {
            auto r = std::make_unique<RunState>();
            r->method = m;
            r->seed = s.first_seed + k;
            r->dir = std::filesystem::path(s.out) / m / ("seed" + std::to_string(r->seed));
            r->name = prefix + m + "/seed" + std::to_string(r->seed);
            runs.push_back(std::move(r));
        }
    return runs;
}

/// The root's preparation of a sweep's folder: the settings check against
/// a folder's earlier sweep, config.json, --fresh-run, and per run its
/// folder, config.json and (finished before) its summary.
inline void prepare_sweep_folder(const Settings& s, const Json& cfg, const std::string& prefix,
                                 const FreshRuns& fresh, RunList& runs) {
    const std::filesystem::path out(s.out);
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
    for (auto& r : runs) {
        std::filesystem::create_directories(r->dir);
        if (read_run_summary(*r)) {
            r->status = 2;
            r->steps = r->history.back().env_steps;
            r->latest = r->final_success;
        }
        Json rc = cfg;
        rc["method"] = r->method;
        rc["seed"] = r->seed;
        rc["steps"] = steps_of(s, r->method);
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
    }
}

/// One run, its summary written; the outcome in r.status (2 done, 3 failed
/// with r.error). Never throws.
template <EnvFamily F>
void run_job(const Settings& s, RunState& r) noexcept {
    r.status = 1;
    try {
        run_one<F>(s, r);
        write_run_summary(r);
        r.status = 2;
    } catch (const std::exception& e) {
        r.error = e.what();
        r.status = 3;
    } catch (...) {
        r.error = "unknown error";
        r.status = 3;
    }
}

/// One sweep (methods x seeds) into s.out; fills *stats_out with the
/// per-method results when given. Returns the exit status.
/// Runs are named "<prefix><method>/seed<k>" (the prefix: an analysis's
/// "<key>-<label>/"); `fresh` names the ones to start over. `exec` runs them
/// (default: LocalExecutor, s.jobs threads of this process); only its root
/// prepares the folder and writes the outputs, and the others return 0.
template <EnvFamily F>
int run_sweep(const Settings& given, std::map<std::string, MethodStats>* stats_out = nullptr,
              const std::string& prefix = "", const FreshRuns& fresh = {}, Executor* exec = nullptr) {
    LocalExecutor local;
    Executor& ex = exec ? *exec : local;
    Settings s = given;
    s.env = std::string(F::name);
    s.jobs = resolved_jobs(s.jobs);
    // Bad tasks and settings are reported before anything is written or run.
    const std::string task_line = describe_tasks<F>(s);
    check_configs<F>(s);

    const std::filesystem::path out(s.out);
    const Json cfg = settings_json(s);
    RunList runs = run_list(s, prefix);
    std::optional<FolderLock> lock;  // one runner per folder
    std::exception_ptr failed_to_prepare;
    if (ex.root()) {
        try {
            std::filesystem::create_directories(out);
            lock.emplace(out);  // before the settings check
            prepare_sweep_folder(s, cfg, prefix, fresh, runs);
        } catch (...) {
            failed_to_prepare = std::current_exception();
        }
    }
    if (!ex.prepared(!failed_to_prepare, out)) {
        if (failed_to_prepare) std::rethrow_exception(failed_to_prepare);
        return 1;  // the root reports why
    }
    if (ex.root()) {
        const auto already = std::count_if(runs.begin(), runs.end(), [](const auto& r) { return r->status == 2; });
        std::printf("%s: %zu runs (%ld finished before), %d in parallel%s, %ld env steps each -> %s\n", s.env.c_str(),
                    runs.size(), static_cast<long>(already), s.jobs, ex.where().c_str(), static_cast<long>(s.steps),
                    s.out.c_str());
        std::printf("target %s\n", task_line.c_str());
        std::fflush(stdout);
    }

    const auto t0 = std::chrono::steady_clock::now();
    ex.execute(runs, s.jobs, [&s](RunState& r) { run_job<F>(s, r); }, s);
    if (!ex.root()) return 0;
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

    int failed = 0;
    for (const auto& r : runs)
        if (r->status == 3) {
            ++failed;
            std::fprintf(stderr, "run %s failed: %s\n", r->name.c_str(), r->error.c_str());
        }
    std::vector<std::string> pngs;
    const ReferenceReturns ref = s.reference_episodes > 0 ? cached_reference_returns<F>(s) : ReferenceReturns{};
    const auto stats = write_sweep_outputs(s, sweep_title<F>(s), runs, wall, pngs, ref);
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
