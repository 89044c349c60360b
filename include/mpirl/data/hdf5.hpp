// mpirl/data/hdf5.hpp
// Demo files in Minari's HDF5 layout (one group per episode), written
// atomically and validated on load. With its data/detail/hdf5_*.hpp (the HDF5
// C-API plumbing), the only mpirl header that includes <hdf5.h>.
//
// Layout (what h5py shows; see docs/data.md for the differences from Minari).
// Strings are fixed-length UTF-8; arrays are single chunks with Fletcher-32
// checksums; the file format is HDF5 1.10's (checksummed metadata).
//   /                       attributes: dataset_id, total_episodes, total_steps,
//                           minari_version, algorithm_name, env_name,
//                           obs_dim, act_dim, task_names, mpirl_format_version
//   /episode_<i>/           attributes: id, total_steps, seed, task_id, success,
//                           first_success (only when recorded)
//       observations        (T+1, obs_dim) float32|float64
//       actions             (T, act_dim)   float32|float64
//       rewards             (T,)           float32|float64
//       terminations        (T,)           bool (HDF5 enum FALSE=0/TRUE=1, as h5py writes)
//       truncations         (T,)           bool
#pragma once

#include <hdf5.h>

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/file.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/data/dataset.hpp"
#include "mpirl/data/detail/hdf5_episode.hpp"
#include "mpirl/data/detail/hdf5_handles.hpp"
#include "mpirl/data/detail/hdf5_io.hpp"
#include "mpirl/data/detail/hdf5_limits.hpp"
#include "mpirl/data/detail/hdf5_memory_image.hpp"
#include "mpirl/data/trajectory.hpp"

namespace mpirl::data {

/// The dataset-level metadata of a demo file (root attributes).
struct DemoFileMetadata {
    /// Minari's dataset id, `(env_name-)dataset_name(-v<version>)`.
    std::string dataset_id = "mpirl-demos-v0";
    /// The mpirl environment the demos come from (e.g. "maze2d"); replaces
    /// Minari's Gymnasium `env_spec`. Empty: not recorded.
    std::string env_name;
    /// How the demos were produced (Minari's `algorithm_name`).
    std::string algorithm_name = "scripted expert";
    /// Name of each task, indexed by task id; may be empty.
    std::vector<std::string> task_names;
    // Filled in by save_demos from the episodes, and read back by load_demos.
    Index obs_dim = 0;
    Index act_dim = 0;
    Index total_episodes = 0;
    Index total_steps = 0;
    /// Version of the Minari layout this file follows (root-attribute
    /// metadata, as Minari 0.3 wrote it).
    std::string minari_version = "0.3.1";
};

/// Options of save_demos.
struct DemoSaveOptions {
    /// Replace an existing file. When false, an existing file is an IoError.
    bool overwrite = false;
};

/// What load_demos checks beyond the file's own consistency. A negative dim
/// or an empty name means "do not check".
struct DemoLoadOptions {
    Index expected_obs_dim = -1;  ///< usually env.obs_dim()
    Index expected_act_dim = -1;  ///< usually env.act_dim()
    std::string expected_env_name;
};

// DemoFileLimits (what load_demos accepts from a file before it allocates
// anything) is in data/detail/hdf5_limits.hpp, included above.

/// A whole demo file: metadata and episodes in file order.
template <class S>
struct DemoFile {
    DemoFileMetadata metadata;
    std::vector<Trajectory<S>> episodes;
};

/// Writes episodes to `path` in Minari's HDF5 layout. The file is built in
/// memory (about its own size), then published with write_file_atomic
/// (`<path>.tmp`, fsync, rename), so a failed save leaves no partial file
/// and the previous `path` intact, and the process can go on using HDF5.
/// Throws IoError if `path` exists and `options.overwrite` is false or on a
/// write failure (naming the system's reason); ShapeError,
/// NumericError or InvalidArgument (naming the episode) on invalid episodes,
/// before anything is written. Returns the metadata as written (dims and
/// totals filled in).
template <class S>
DemoFileMetadata save_demos(const std::filesystem::path& path, const std::vector<Trajectory<S>>& episodes,
                            DemoFileMetadata meta = {}, const DemoSaveOptions& options = {}) {
    namespace fs = std::filesystem;
    const std::string file = path.string();
    if (episodes.empty()) throw InvalidArgument("save_demos: no episodes to write to '" + file + "'");
    for (std::size_t i = 0; i < episodes.size(); ++i) {
        const std::string where = "save_demos: episode " + std::to_string(i);
        const auto& e = episodes[i];
        e.validate(where);
        if (e.length() < 1) throw InvalidArgument(where + " has no steps");
        if (e.obs_dim() != episodes.front().obs_dim())
            throw ShapeError(where + " has obs_dim " + std::to_string(e.obs_dim()) + ", episode 0 has " +
                             std::to_string(episodes.front().obs_dim()));
        if (e.act_dim() != episodes.front().act_dim())
            throw ShapeError(where + " has act_dim " + std::to_string(e.act_dim()) + ", episode 0 has " +
                             std::to_string(episodes.front().act_dim()));
        if (!meta.task_names.empty() && e.task_id() >= static_cast<Index>(meta.task_names.size()))
            throw InvalidArgument(where + " has task id " + std::to_string(e.task_id()) + " but only " +
                                  std::to_string(meta.task_names.size()) + " task names are given");
    }
    std::error_code ec;
    if (!options.overwrite && fs::exists(path, ec))
        throw IoError("save_demos: '" + file + "' exists; pass overwrite = true to replace it");

    meta.obs_dim = episodes.front().obs_dim();
    meta.act_dim = episodes.front().act_dim();
    meta.total_episodes = static_cast<Index>(episodes.size());
    meta.total_steps = 0;
    for (const auto& e : episodes) meta.total_steps += e.length();

    const detail::h5::ErrorSilencer silence;
    // Built in memory, published by write_file_atomic: see MemoryImage.
    detail::h5::MemoryImage image;
    {
        detail::h5::Writer w(file);
        using detail::h5::Id;
        Id fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
        // The HDF5 1.10 file format checksums every metadata block and
        // indexes a single-chunk dataset without a B-tree (smaller files);
        // any reader built on HDF5 >= 1.10 (h5py, Minari) opens it.
        if (!fapl || H5Pset_fclose_degree(fapl.get(), H5F_CLOSE_STRONG) < 0 ||
            H5Pset_libver_bounds(fapl.get(), H5F_LIBVER_V110, H5F_LIBVER_V110) < 0 || !image.attach(fapl.get()))
            w.fail("file access properties");
        // No modification times in object headers: the same demos give the
        // same bytes, so files can be compared and hashed.
        Id fcpl(H5Pcreate(H5P_FILE_CREATE), H5Pclose);
        if (!fcpl || H5Pset_obj_track_times(fcpl.get(), false) < 0) w.fail("file creation properties");
        // The name only labels the in-memory file; nothing is created on disk.
        Id f(H5Fcreate(file.c_str(), H5F_ACC_TRUNC, fcpl.get(), fapl.get()), H5Fclose);
        if (!f) w.fail("the file (cannot create it)");
        w.attr_string(f.get(), "dataset_id", meta.dataset_id);
        w.attr_i64(f.get(), "total_episodes", meta.total_episodes);
        w.attr_i64(f.get(), "total_steps", meta.total_steps);
        w.attr_string(f.get(), "minari_version", meta.minari_version);
        w.attr_string(f.get(), "algorithm_name", meta.algorithm_name);
        w.attr_string(f.get(), "env_name", meta.env_name);
        w.attr_i64(f.get(), "obs_dim", meta.obs_dim);
        w.attr_i64(f.get(), "act_dim", meta.act_dim);
        w.attr_i64(f.get(), "mpirl_format_version", 1);
        if (!meta.task_names.empty()) w.attr_strings(f.get(), "task_names", meta.task_names);
        for (std::size_t i = 0; i < episodes.size(); ++i) detail::h5::write_episode(w, f.get(), i, episodes[i]);
        if (!f.close()) w.fail("the file (closing it failed)");
    }
    const auto [data, size] = image.bytes(file);
    write_file_atomic(path, data, size, "save_demos");
    return meta;
}

/// Every demo of a task dataset.
template <class S>
DemoFileMetadata save_demos(const std::filesystem::path& path, const TaskDataset<S>& data, DemoFileMetadata meta = {},
                            const DemoSaveOptions& options = {}) {
    return save_demos(path, data.demos(), std::move(meta), options);
}

/// Every demo of a multi-task dataset, task after task.
template <class S>
DemoFileMetadata save_demos(const std::filesystem::path& path, const MultiTaskDataset<S>& data,
                            DemoFileMetadata meta = {}, const DemoSaveOptions& options = {}) {
    std::vector<Trajectory<S>> all;
    for (Index id : data.task_ids())
        for (const auto& d : data.task(id).demos()) all.push_back(d);
    return save_demos(path, all, std::move(meta), options);
}

/// Reads and validates a demo file. Throws IoError if it cannot be opened,
/// FormatError naming the file, episode and field for anything else: not an
/// HDF5 file, truncated or corrupted, missing Minari root attributes, missing
/// group/dataset/attribute, wrong type, rank or shape, T+1 vs T mismatch,
/// dims that differ between episodes or from `options`, non-finite values,
/// flags other than 0/1, totals that disagree with the episodes. Float
/// arrays stored as float64 are converted to S on read.
template <class S = float>
DemoFile<S> load_demos(const std::filesystem::path& path, const DemoLoadOptions& options = {}) try {
    namespace fs = std::filesystem;
    using detail::h5::Id;
    const std::string file = path.string();
    std::error_code ec;
    if (!fs::exists(path, ec)) throw IoError("load_demos: '" + file + "' does not exist");
    if (!fs::is_regular_file(path, ec)) throw IoError("load_demos: '" + file + "' is not a regular file");
    const std::uintmax_t file_bytes = fs::file_size(path, ec);
    if (ec) throw IoError("load_demos: cannot read the size of '" + file + "': " + ec.message());
    const detail::h5::ErrorSilencer silence;
    const detail::h5::Reader r(file, file_bytes);
    const htri_t is_h5 = H5Fis_hdf5(file.c_str());
    if (is_h5 == 0) throw FormatError(file + ": not an HDF5 file");
    if (is_h5 < 0) throw IoError(file + ": cannot be read" + detail::h5::last_error());
    Id fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
    if (!fapl || H5Pset_fclose_degree(fapl.get(), H5F_CLOSE_STRONG) < 0)
        throw IoError(file + ": cannot set up HDF5 file access" + detail::h5::last_error());
    Id f(H5Fopen(file.c_str(), H5F_ACC_RDONLY, fapl.get()), H5Fclose);
    if (!f) throw FormatError(file + ": cannot be opened as HDF5 (truncated or corrupted?)" + detail::h5::last_error());

    DemoFile<S> out;
    auto& meta = out.metadata;
    for (const char* a : {"dataset_id", "total_episodes", "total_steps", "minari_version"})
        if (!r.has_attr(f.get(), a))
            r.fail(std::string("root attribute '") + a + "'",
                   "missing: not a demo file in Minari's layout (Minari >= 0.4 keeps metadata in a separate "
                   "metadata.json, which mpirl does not read)");
    meta.dataset_id = r.attr_string(f.get(), "dataset_id", "/");
    meta.minari_version = r.attr_string(f.get(), "minari_version", "/");
    const std::int64_t total_episodes = r.attr_int(f.get(), "total_episodes", "/");
    const std::int64_t total_steps = r.attr_int(f.get(), "total_steps", "/");
    if (total_episodes < 1) r.fail("/total_episodes", "must be >= 1, got " + std::to_string(total_episodes));
    if (static_cast<std::uint64_t>(total_episodes) > DemoFileLimits::max_extent)
        r.fail("/total_episodes", "is " + std::to_string(total_episodes) + ", above the limit of " +
                                      std::to_string(DemoFileLimits::max_extent));
    meta.algorithm_name = r.has_attr(f.get(), "algorithm_name") ? r.attr_string(f.get(), "algorithm_name", "/") : "";
    meta.env_name = r.has_attr(f.get(), "env_name") ? r.attr_string(f.get(), "env_name", "/") : "";
    if (r.has_attr(f.get(), "task_names")) meta.task_names = r.attr_strings(f.get(), "task_names", "/");
    if (!options.expected_env_name.empty() && meta.env_name != options.expected_env_name)
        r.fail("/env_name", "is '" + meta.env_name + "', expected '" + options.expected_env_name + "'");

    // Optional, but when present a dim must be one: a negative value is not
    // "unknown", it is a corrupt or foreign file.
    auto root_dim = [&](const char* name) -> Index {
        if (!r.has_attr(f.get(), name)) return -1;
        const std::int64_t v = r.attr_int(f.get(), name, "/");
        if (v < 1 || static_cast<std::uint64_t>(v) > DemoFileLimits::max_extent)
            r.fail(std::string("/") + name, "must be >= 1, got " + std::to_string(v));
        return static_cast<Index>(v);
    };
    Index obs_dim = root_dim("obs_dim");
    Index act_dim = root_dim("act_dim");
    if (options.expected_obs_dim >= 0 && obs_dim >= 0 && obs_dim != options.expected_obs_dim)
        r.fail("/obs_dim", "is " + std::to_string(obs_dim) + ", but the environment has obs_dim " +
                               std::to_string(options.expected_obs_dim));
    if (options.expected_act_dim >= 0 && act_dim >= 0 && act_dim != options.expected_act_dim)
        r.fail("/act_dim", "is " + std::to_string(act_dim) + ", but the environment has act_dim " +
                               std::to_string(options.expected_act_dim));
    if (obs_dim < 0) obs_dim = options.expected_obs_dim;
    if (act_dim < 0) act_dim = options.expected_act_dim;

    // Count the episode groups so a file with more or fewer than its
    // total_episodes attribute claims is rejected.
    // One pass over the links (looking links up by index sorts them per call).
    std::int64_t groups = 0;
    auto count = [](hid_t, const char* name, const H5L_info_t*, void* n) -> herr_t {
        if (detail::h5::starts_with(name, "episode_")) ++*static_cast<std::int64_t*>(n);
        return 0;
    };
    hsize_t at = 0;
    if (H5Literate(f.get(), H5_INDEX_NAME, H5_ITER_NATIVE, &at, count, &groups) < 0)
        r.fail("/", "root group cannot be listed");
    if (groups != total_episodes)
        r.fail("/total_episodes", "is " + std::to_string(total_episodes) + " but the file has " +
                                      std::to_string(groups) + " episode groups");

    std::int64_t steps = 0;
    out.episodes.reserve(static_cast<std::size_t>(total_episodes));
    for (std::int64_t i = 0; i < total_episodes; ++i) {
        // Dims (from the root attributes, the options or episode 0) are
        // enforced inside, with the episode named.
        auto tr = detail::h5::read_episode<S>(r, f.get(), static_cast<Index>(i), obs_dim, act_dim);
        if (!meta.task_names.empty() && tr.task_id() >= static_cast<Index>(meta.task_names.size()))
            r.fail("episode_" + std::to_string(i) + "/task_id",
                   "is " + std::to_string(tr.task_id()) + " but the file names only " +
                       std::to_string(meta.task_names.size()) + " tasks");
        steps += tr.length();
        out.episodes.push_back(std::move(tr));
    }
    if (steps != total_steps)
        r.fail("/total_steps", "is " + std::to_string(total_steps) + " but the episodes hold " +
                                   std::to_string(steps) + " steps");
    meta.obs_dim = obs_dim;
    meta.act_dim = act_dim;
    meta.total_episodes = static_cast<Index>(total_episodes);
    meta.total_steps = static_cast<Index>(total_steps);
    return out;
} catch (...) {
    mpirl::detail::rethrow_as_file_error(path.string());
}

/// The root metadata of a demo file (the whole file is validated).
inline DemoFileMetadata read_demo_metadata(const std::filesystem::path& path, const DemoLoadOptions& options = {}) {
    return load_demos<float>(path, options).metadata;
}

/// The demos of one task in a file, in file order. InvalidArgument if the
/// file holds none of that task.
template <class S = float>
TaskDataset<S> load_task_dataset(const std::filesystem::path& path, Index task_id,
                                 const DemoLoadOptions& options = {}) {
    DemoFile<S> f = load_demos<S>(path, options);
    TaskDataset<S> out(task_id);
    std::vector<Index> seen;
    for (auto& e : f.episodes) {
        if (e.task_id() == task_id)
            out.add(std::move(e));
        else if (std::find(seen.begin(), seen.end(), e.task_id()) == seen.end())
            seen.push_back(e.task_id());
    }
    if (out.empty()) {
        std::string tasks;
        for (Index t : seen) tasks += (tasks.empty() ? "" : ", ") + std::to_string(t);
        throw InvalidArgument("load_task_dataset: '" + path.string() + "' holds no demos of task " +
                              std::to_string(task_id) + " (it holds tasks " + tasks + ")");
    }
    return out;
}

/// Every demo of several files, grouped by task. Files must agree on the
/// dims and, where recorded, on the environment name.
template <class S = float>
MultiTaskDataset<S> load_multi_task_dataset(const std::vector<std::filesystem::path>& paths,
                                            const DemoLoadOptions& options = {}) {
    if (paths.empty()) throw InvalidArgument("load_multi_task_dataset: no files given");
    MultiTaskDataset<S> out;
    std::string env_name, env_file;
    for (const auto& p : paths) {
        DemoFile<S> f = load_demos<S>(p, options);
        if (!f.metadata.env_name.empty()) {
            if (!env_name.empty() && env_name != f.metadata.env_name)
                throw FormatError(p.string() + ": demos of environment '" + f.metadata.env_name + "', but '" +
                                  env_file + "' holds '" + env_name + "'");
            env_name = f.metadata.env_name;
            env_file = p.string();
        }
        try {
            for (auto& e : f.episodes) out.add(std::move(e));
        } catch (const ShapeError& e) {
            throw ShapeError(p.string() + ": " + e.what());
        }
    }
    return out;
}

/// Every demo of one file, grouped by task.
template <class S = float>
MultiTaskDataset<S> load_multi_task_dataset(const std::filesystem::path& path, const DemoLoadOptions& options = {}) {
    return load_multi_task_dataset<S>(std::vector<std::filesystem::path>{path}, options);
}

}  // namespace mpirl::data
