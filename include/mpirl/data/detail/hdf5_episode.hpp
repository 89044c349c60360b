// mpirl/data/detail/hdf5_episode.hpp
// One episode group of Minari's layout (/episode_<i>/: attributes and the
// five per-step datasets) written from and read into a Trajectory.
#pragma once

#include <hdf5.h>

#include <Eigen/Core>

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

#include "mpirl/core/types.hpp"
#include "mpirl/data/detail/hdf5_handles.hpp"
#include "mpirl/data/detail/hdf5_io.hpp"
#include "mpirl/data/detail/hdf5_types.hpp"
#include "mpirl/data/trajectory.hpp"

namespace mpirl::data::detail::h5 {

template <class S>
void write_episode(const Writer& w, hid_t file, std::size_t index, const Trajectory<S>& tr) {
    const std::string gname = "episode_" + std::to_string(index);
    const std::string where = gname + "/";
    Id gcpl(H5Pcreate(H5P_GROUP_CREATE), H5Pclose);
    if (!gcpl || H5Pset_obj_track_times(gcpl.get(), false) < 0) w.fail("creation properties of '" + gname + "'");
    Id g(H5Gcreate2(file, gname.c_str(), H5P_DEFAULT, gcpl.get(), H5P_DEFAULT), H5Gclose);
    if (!g) w.fail("group '" + gname + "'");
    const auto T = static_cast<hsize_t>(tr.length());
    w.attr_i64(g.get(), "id", static_cast<std::int64_t>(index), where);
    w.attr_i64(g.get(), "total_steps", static_cast<std::int64_t>(T), where);
    w.attr_u64(g.get(), "seed", tr.seed(), where);
    w.attr_i64(g.get(), "task_id", static_cast<std::int64_t>(tr.task_id()), where);
    w.attr_bool(g.get(), "success", tr.success(), where);
    if (tr.first_success() >= 0)
        w.attr_i64(g.get(), "first_success", static_cast<std::int64_t>(tr.first_success()), where);

    // Views may carry an outer stride; copy to plain matrices for the writes.
    const Matrix<S> obs = tr.observations();
    const Matrix<S> act = tr.actions();
    const Vector<S> rew = tr.rewards();
    const hsize_t obs_dims[2] = {T + 1, static_cast<hsize_t>(tr.obs_dim())};
    const hsize_t act_dims[2] = {T, static_cast<hsize_t>(tr.act_dim())};
    w.dataset(g.get(), "observations", 2, obs_dims, file_float<S>(), native_float<S>(), obs.data(), where);
    w.dataset(g.get(), "actions", 2, act_dims, file_float<S>(), native_float<S>(), act.data(), where);
    w.dataset(g.get(), "rewards", 1, &T, file_float<S>(), native_float<S>(), rew.data(), where);
    const Id bt = bool_type();
    std::vector<std::int8_t> flags(T);
    for (hsize_t t = 0; t < T; ++t) flags[t] = tr.terminations()[t] ? 1 : 0;
    w.dataset(g.get(), "terminations", 1, &T, bt.get(), bt.get(), flags.data(), where);
    for (hsize_t t = 0; t < T; ++t) flags[t] = tr.truncations()[t] ? 1 : 0;
    w.dataset(g.get(), "truncations", 1, &T, bt.get(), bt.get(), flags.data(), where);
}

template <class S>
Trajectory<S> read_episode(const Reader& r, hid_t file, Index index, Index& obs_dim, Index& act_dim) {
    const std::string gname = "episode_" + std::to_string(index);
    const std::string where = gname + "/";
    if (H5Lexists(file, gname.c_str(), H5P_DEFAULT) <= 0) r.fail(gname, "missing episode group");
    Id g(H5Gopen2(file, gname.c_str(), H5P_DEFAULT), H5Gclose);
    if (!g) r.fail(gname, "is not a group");

    for (const char* a : {"id", "total_steps"})
        if (!r.has_attr(g.get(), a)) r.fail(where + a, "missing attribute");
    const std::int64_t id = r.attr_int(g.get(), "id", where);
    if (id != index) r.fail(where + "id", "is " + std::to_string(id) + ", expected " + std::to_string(index));
    const std::int64_t total_steps = r.attr_int(g.get(), "total_steps", where);
    const std::uint64_t seed = r.has_attr(g.get(), "seed") ? r.attr_uint(g.get(), "seed", where) : 0;
    const std::int64_t task_id = r.has_attr(g.get(), "task_id") ? r.attr_int(g.get(), "task_id", where) : 0;
    if (task_id < 0) r.fail(where + "task_id", "must be >= 0, got " + std::to_string(task_id));
    const bool success = r.has_attr(g.get(), "success") && r.attr_bool(g.get(), "success", where);

    auto [act_d, act_dims] = r.open_dataset(g.get(), "actions", 2, where);
    const auto T = static_cast<Index>(act_dims[0]);
    if (T < 1) r.fail(where + "actions", "episode has no steps");
    if (total_steps != T)
        r.fail(where + "total_steps", "is " + std::to_string(total_steps) + " but actions has " + std::to_string(T) +
                                          " rows");
    auto [obs_d, obs_dims] = r.open_dataset(g.get(), "observations", 2, where);
    if (static_cast<Index>(obs_dims[0]) != T + 1)
        r.fail(where + "observations", "has " + std::to_string(obs_dims[0]) + " rows, expected T+1 = " +
                                           std::to_string(T + 1) + " (initial and final observation included)");
    const auto od = static_cast<Index>(obs_dims[1]);
    const auto ad = static_cast<Index>(act_dims[1]);
    if (od < 1) r.fail(where + "observations", "has no columns");
    if (ad < 1) r.fail(where + "actions", "has no columns");
    if (obs_dim >= 0 && od != obs_dim)
        r.fail(where + "observations", "has obs_dim " + std::to_string(od) + ", expected " + std::to_string(obs_dim));
    if (act_dim >= 0 && ad != act_dim)
        r.fail(where + "actions", "has act_dim " + std::to_string(ad) + ", expected " + std::to_string(act_dim));
    obs_dim = od;
    act_dim = ad;

    auto [rew_d, rew_dims] = r.open_dataset(g.get(), "rewards", 1, where);
    auto [term_d, term_dims] = r.open_dataset(g.get(), "terminations", 1, where);
    auto [trunc_d, trunc_dims] = r.open_dataset(g.get(), "truncations", 1, where);
    for (const auto& [name, dims] : {std::pair{"rewards", rew_dims}, std::pair{"terminations", term_dims},
                                     std::pair{"truncations", trunc_dims}})
        if (static_cast<Index>(dims[0]) != T)
            r.fail(where + name, "has " + std::to_string(dims[0]) + " entries, expected " + std::to_string(T) +
                                     " (one per step)");

    // Row-major (n, dim) on disk is column-major dim x n in memory.
    Matrix<S> obs(od, T + 1);
    Matrix<S> act(ad, T);
    Vector<S> rew(T);
    r.read_floats(obs_d.get(), obs.data(), where + "observations");
    r.read_floats(act_d.get(), act.data(), where + "actions");
    r.read_floats(rew_d.get(), rew.data(), where + "rewards");
    if (!obs.allFinite()) r.fail(where + "observations", "contains NaN or inf");
    if (!act.allFinite()) r.fail(where + "actions", "contains NaN or inf");
    if (!rew.allFinite()) r.fail(where + "rewards", "contains NaN or inf");
    auto term = r.read_flags(term_d.get(), static_cast<std::size_t>(T), where + "terminations");
    auto trunc = r.read_flags(trunc_d.get(), static_cast<std::size_t>(T), where + "truncations");
    Trajectory<S> tr(std::move(obs), std::move(act), std::move(rew), std::move(term), std::move(trunc), success,
                     static_cast<Index>(task_id), seed);
    if (r.has_attr(g.get(), "first_success")) {
        const std::int64_t first = r.attr_int(g.get(), "first_success", where);
        if (first < -1 || first >= T)
            r.fail(where + "first_success", "is " + std::to_string(first) + ", outside [-1, " + std::to_string(T) + ")");
        if (first >= 0 && !success) r.fail(where + "first_success", "is set but success is false");
        tr.set_first_success(static_cast<Index>(first));
    }
    return tr;
}

inline bool starts_with(const char* s, const char* prefix) { return std::strncmp(s, prefix, std::strlen(prefix)) == 0; }

}  // namespace mpirl::data::detail::h5
