// Demo files in Minari's HDF5 layout: round trips, atomic writes, overwrite
// protection, and every malformed-file case (broken with the HDF5 C API or by
// cutting and corrupting bytes).
#include <catch2/catch.hpp>

#include <mpirl/data/hdf5.hpp>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>

#include <unistd.h>

#include "../fault/file_size_limit.hpp"
#include "point_env.hpp"

namespace fs = std::filesystem;
using namespace mpirl;
using mpirl_test::make_trajectory;

namespace {

// One folder per process, removed at exit: ctest runs test cases as
// parallel processes, and several builds may run their suites at once.
struct TempDir {
    fs::path path = fs::temp_directory_path() / ("mpirl_test_data_" + std::to_string(::getpid()));
    TempDir() { fs::create_directories(path); }
    ~TempDir() {
        std::error_code ec;
        fs::remove_all(path, ec);
    }
};

fs::path temp_file(const std::string& name) {
    static const TempDir dir;
    const fs::path p = dir.path / name;
    fs::remove(p);
    return p;
}

template <class S = float>
std::vector<data::Trajectory<S>> sample_episodes() {
    return {make_trajectory<S>(6, 1, 11), make_trajectory<S>(9, 0, 12), make_trajectory<S>(4, 1, 13)};
}

data::DemoFileMetadata sample_meta() {
    data::DemoFileMetadata m;
    m.dataset_id = "point-expert-v0";
    m.env_name = "point";
    m.task_names = {"north-east", "north-west", "south-west", "south-east"};
    return m;
}

fs::path write_sample(const std::string& name) {
    const fs::path p = temp_file(name);
    data::save_demos(p, sample_episodes(), sample_meta());
    return p;
}

// Opens `p` read-write with the C API and lets `edit` break it.
void edit_file(const fs::path& p, const std::function<void(hid_t)>& edit) {
    const hid_t f = H5Fopen(p.string().c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    REQUIRE(f >= 0);
    edit(f);
    REQUIRE(H5Fclose(f) >= 0);
}

void replace_dataset(hid_t f, const std::string& path, std::vector<hsize_t> dims, hid_t type, const void* data) {
    REQUIRE(H5Ldelete(f, path.c_str(), H5P_DEFAULT) >= 0);
    const hid_t space = H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr);
    const hid_t d = H5Dcreate2(f, path.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    REQUIRE(d >= 0);
    if (data) REQUIRE(H5Dwrite(d, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) >= 0);
    H5Dclose(d);
    H5Sclose(space);
}

void set_int_attr(hid_t f, const std::string& obj, const char* name, std::int64_t v) {
    const hid_t o = H5Oopen(f, obj.c_str(), H5P_DEFAULT);
    REQUIRE(o >= 0);
    if (H5Aexists(o, name) > 0) H5Adelete(o, name);
    const hid_t space = H5Screate(H5S_SCALAR);
    const hid_t a = H5Acreate2(o, name, H5T_STD_I64LE, space, H5P_DEFAULT, H5P_DEFAULT);
    REQUIRE(H5Awrite(a, H5T_NATIVE_INT64, &v) >= 0);
    H5Aclose(a);
    H5Sclose(space);
    H5Oclose(o);
}

void delete_attr(hid_t f, const std::string& obj, const char* name) {
    const hid_t o = H5Oopen(f, obj.c_str(), H5P_DEFAULT);
    REQUIRE(o >= 0);
    REQUIRE(H5Adelete(o, name) >= 0);
    H5Oclose(o);
}

// Sets one float of a dataset (stored as float32 by the sample writer).
void poke_float(hid_t f, const std::string& path, std::size_t at, float v) {
    const hid_t d = H5Dopen2(f, path.c_str(), H5P_DEFAULT);
    REQUIRE(d >= 0);
    const hid_t space = H5Dget_space(d);
    const auto n = static_cast<std::size_t>(H5Sget_simple_extent_npoints(space));
    std::vector<float> buf(n);
    REQUIRE(H5Dread(d, H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.data()) >= 0);
    buf[at] = v;
    REQUIRE(H5Dwrite(d, H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.data()) >= 0);
    H5Sclose(space);
    H5Dclose(d);
}

std::vector<char> read_bytes(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void write_bytes(const fs::path& p, const std::vector<char>& bytes) {
    std::ofstream out(p, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

data::DemoLoadOptions expect_dims(Index obs, Index act) {
    data::DemoLoadOptions o;
    o.expected_obs_dim = obs;
    o.expected_act_dim = act;
    return o;
}

// Breaks a fresh sample file with `edit`; loading must throw a FormatError
// whose message contains every fragment.
void expect_format_error(const std::string& name, const std::function<void(hid_t)>& edit,
                         const std::vector<std::string>& fragments, const data::DemoLoadOptions& opts = {}) {
    const fs::path p = write_sample(name + ".hdf5");
    edit_file(p, edit);
    try {
        (void)data::load_demos<float>(p, opts);
        FAIL("loading a file with " << name << " did not throw");
    } catch (const FormatError& e) {
        const std::string msg = e.what();
        INFO(msg);
        CHECK_THAT(msg, Catch::Contains(p.string()));
        for (const auto& f : fragments) CHECK_THAT(msg, Catch::Contains(f));
    }
}

}  // namespace

TEMPLATE_TEST_CASE("HDF5: round trip is bit-exact", "[data][hdf5]", float, double) {
    using S = TestType;
    const fs::path p = temp_file("roundtrip.hdf5");
    auto eps = sample_episodes<S>();
    eps[1].set_seed(std::numeric_limits<std::uint64_t>::max() - 3);
    eps[2].set_success(true);
    eps[0].set_first_success(2);  // the first success step round-trips too (absent when not recorded)
    const auto written = data::save_demos(p, eps, sample_meta());
    REQUIRE(written.total_episodes == 3);
    REQUIRE(written.total_steps == 19);
    REQUIRE(written.obs_dim == 4);
    REQUIRE_FALSE(fs::exists(p.string() + ".tmp"));

    const data::DemoFile<S> f = data::load_demos<S>(p);
    REQUIRE(f.episodes.size() == 3);
    for (std::size_t i = 0; i < 3; ++i) REQUIRE(f.episodes[i] == eps[i]);
    REQUIRE(f.metadata.dataset_id == "point-expert-v0");
    REQUIRE(f.metadata.env_name == "point");
    REQUIRE(f.metadata.task_names == sample_meta().task_names);
    REQUIRE(f.metadata.algorithm_name == "scripted expert");
    REQUIRE(f.metadata.minari_version == written.minari_version);
    REQUIRE(f.metadata.obs_dim == 4);
    REQUIRE(f.metadata.act_dim == 2);
    REQUIRE(f.metadata.total_episodes == 3);
    REQUIRE(f.metadata.total_steps == 19);
}

TEST_CASE("HDF5: float64 files load as float", "[data][hdf5]") {
    const fs::path p = temp_file("double.hdf5");
    const auto eps = sample_episodes<double>();
    data::save_demos(p, eps, sample_meta());
    const auto f = data::load_demos<float>(p);
    REQUIRE(f.episodes[1].observations().isApprox(eps[1].observations().cast<float>()));
    REQUIRE(f.episodes[1].observations() == eps[1].observations().cast<float>());
}

TEST_CASE("HDF5: datasets load by task and from several files", "[data][hdf5]") {
    const fs::path a = write_sample("tasks_a.hdf5");
    const fs::path b = temp_file("tasks_b.hdf5");
    data::save_demos(b, std::vector<data::Trajectory<float>>{make_trajectory<float>(5, 3, 21)}, sample_meta());

    const auto t1 = data::load_task_dataset<float>(a, 1);
    REQUIRE(t1.size() == 2);
    REQUIRE(t1.demo(1) == sample_episodes()[2]);
    REQUIRE_THROWS_WITH(data::load_task_dataset<float>(a, 2), Catch::Contains("no demos of task 2") &&
                                                            Catch::Contains("tasks 1, 0"));

    const auto m = data::load_multi_task_dataset<float>({a, b});
    REQUIRE(m.task_ids() == std::vector<Index>{0, 1, 3});
    REQUIRE(m.num_demos() == 4);

    // Saving a dataset and reading it back gives the same demos per task.
    const fs::path c = temp_file("tasks_c.hdf5");
    data::save_demos(c, m, sample_meta());
    const auto m2 = data::load_multi_task_dataset<float>(c);
    REQUIRE(m2.task(1).demo(0) == m.task(1).demo(0));
    REQUIRE(m2.num_transitions() == m.num_transitions());

    // Files from different environments or with different dims do not mix.
    const fs::path other_env = temp_file("tasks_env.hdf5");
    auto meta = sample_meta();
    meta.env_name = "maze2d";
    data::save_demos(other_env, sample_episodes(), meta);
    REQUIRE_THROWS_WITH(data::load_multi_task_dataset<float>({a, other_env}),
                        Catch::Contains("maze2d") && Catch::Contains("point"));
    const fs::path other_dims = temp_file("tasks_dims.hdf5");
    data::save_demos(other_dims, std::vector<data::Trajectory<float>>{make_trajectory<float>(5, 0, 1, 6, 2)}, sample_meta());
    REQUIRE_THROWS_AS(data::load_multi_task_dataset<float>({a, other_dims}), ShapeError);
    REQUIRE_THROWS_WITH(data::load_multi_task_dataset<float>({a, other_dims}), Catch::Contains(other_dims.string()));
}

TEST_CASE("HDF5: an existing file is not overwritten unless asked", "[data][hdf5]") {
    const fs::path p = write_sample("overwrite.hdf5");
    const auto before = read_bytes(p);
    const std::vector<data::Trajectory<float>> one{make_trajectory<float>(3, 0, 99)};
    REQUIRE_THROWS_AS(data::save_demos(p, one, sample_meta()), IoError);
    REQUIRE_THROWS_WITH(data::save_demos(p, one, sample_meta()), Catch::Contains("exists") && Catch::Contains("overwrite"));
    REQUIRE(read_bytes(p) == before);
    data::save_demos(p, one, sample_meta(), data::DemoSaveOptions{.overwrite = true});
    REQUIRE(data::load_demos<float>(p).episodes.size() == 1);
}

TEST_CASE("HDF5: invalid episodes are refused before anything is written", "[data][hdf5]") {
    const fs::path p = temp_file("refused.hdf5");
    REQUIRE_THROWS_AS(data::save_demos(p, std::vector<data::Trajectory<float>>{}, sample_meta()), InvalidArgument);
    auto eps = sample_episodes();
    eps.push_back(make_trajectory<float>(3, 0, 5, 5, 2));
    REQUIRE_THROWS_WITH(data::save_demos(p, eps, sample_meta()), Catch::Contains("episode 3") && Catch::Contains("obs_dim 5"));
    MatrixF obs = MatrixF::Zero(4, 3);
    obs(2, 1) = std::numeric_limits<float>::quiet_NaN();
    const std::vector<bool> flags(2, false);
    const std::vector<data::Trajectory<float>> nan{data::Trajectory<float>(obs, MatrixF::Zero(2, 2), VectorF::Zero(2), flags, flags)};
    REQUIRE_THROWS_AS(data::save_demos(p, nan, sample_meta()), NumericError);
    const std::vector<data::Trajectory<float>> far_task{make_trajectory<float>(3, 9, 5)};
    REQUIRE_THROWS_WITH(data::save_demos(p, far_task, sample_meta()), Catch::Contains("task id 9"));
    const std::vector<data::Trajectory<float>> no_steps{data::Trajectory<float>(MatrixF::Zero(4, 1), MatrixF::Zero(2, 0),
                                                                    VectorF::Zero(0), {}, {})};
    REQUIRE_THROWS_WITH(data::save_demos(p, no_steps, sample_meta()), Catch::Contains("no steps"));
    REQUIRE_FALSE(fs::exists(p));
    REQUIRE_FALSE(fs::exists(p.string() + ".tmp"));

    // An unwritable destination is an IoError and leaves no temporary file.
    const fs::path missing_dir = temp_file("no_such_dir") / "demos.hdf5";
    REQUIRE_THROWS_AS(data::save_demos(missing_dir, sample_episodes(), sample_meta()), IoError);
}

TEST_CASE("HDF5: files that are missing, foreign, truncated or corrupted", "[data][hdf5]") {
    const fs::path missing = temp_file("does_not_exist.hdf5");
    try {
        (void)data::load_demos<float>(missing);
        FAIL("no exception");
    } catch (const FormatError&) {
        FAIL("a missing file is an IoError, not a FormatError");
    } catch (const IoError& e) {
        REQUIRE_THAT(e.what(), Catch::Contains("does not exist"));
    }

    const fs::path text = temp_file("text.hdf5");
    std::ofstream(text) << "observations,actions\n1,2\n";
    REQUIRE_THROWS_AS(data::load_demos<float>(text), FormatError);
    REQUIRE_THROWS_WITH(data::load_demos<float>(text), Catch::Contains("not an HDF5 file"));

    const fs::path good = write_sample("to_truncate.hdf5");
    const auto bytes = read_bytes(good);
    for (const double keep : {0.9, 0.5, 0.1}) {
        const fs::path cut = temp_file("truncated.hdf5");
        write_bytes(cut, std::vector<char>(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(
                                                                               keep * static_cast<double>(bytes.size()))));
        INFO("kept " << keep << " of the file");
        REQUIRE_THROWS_AS(data::load_demos<float>(cut), FormatError);
        REQUIRE_THROWS_WITH(data::load_demos<float>(cut), Catch::Contains(cut.string()));
    }

    // Zeroed superblock: the signature is gone.
    auto corrupt = bytes;
    std::fill(corrupt.begin(), corrupt.begin() + 16, '\0');
    const fs::path bad = temp_file("corrupt.hdf5");
    write_bytes(bad, corrupt);
    REQUIRE_THROWS_AS(data::load_demos<float>(bad), FormatError);

    // A flipped byte inside an array: the Fletcher-32 checksum catches it.
    {
        auto eps = sample_episodes();
        MatrixF obs = eps[1].observations();
        obs(2, 3) = 12345.678f;
        eps[1] = data::Trajectory<float>(obs, eps[1].actions(), eps[1].rewards(), eps[1].terminations(),
                                   eps[1].truncations(), false, 0, 12);
        const fs::path marked = temp_file("marked.hdf5");
        data::save_demos(marked, eps, sample_meta());
        auto raw = read_bytes(marked);
        const float marker = 12345.678f;
        char pattern[sizeof(float)];
        std::memcpy(pattern, &marker, sizeof(float));
        const auto at = std::search(raw.begin(), raw.end(), pattern, pattern + sizeof(float));
        REQUIRE(at != raw.end());
        *at ^= 0x01;  // still a finite float: only the checksum can tell
        const fs::path flipped = temp_file("flipped.hdf5");
        write_bytes(flipped, raw);
        REQUIRE_THROWS_AS(data::load_demos<float>(flipped), FormatError);
        REQUIRE_THROWS_WITH(data::load_demos<float>(flipped), Catch::Contains("episode_1/observations"));
    }

    // An HDF5 file that is not a Minari-layout demo file.
    const fs::path foreign = temp_file("foreign.hdf5");
    const hid_t f = H5Fcreate(foreign.string().c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    const hid_t g = H5Gcreate2(f, "images", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    H5Gclose(g);
    H5Fclose(f);
    REQUIRE_THROWS_WITH(data::load_demos<float>(foreign), Catch::Contains("dataset_id") && Catch::Contains("Minari"));
}

TEST_CASE("HDF5: malformed episodes name the file, episode and field", "[data][hdf5]") {
    SECTION("a missing episode group") {
        expect_format_error("missing_group", [](hid_t f) { H5Ldelete(f, "episode_1", H5P_DEFAULT); },
                            {"total_episodes", "is 3", "2 episode groups"});
        expect_format_error("renamed_group",
                            [](hid_t f) { H5Lmove(f, "episode_1", f, "episode_7", H5P_DEFAULT, H5P_DEFAULT); },
                            {"episode_1", "missing episode group"});
    }
    SECTION("a missing dataset") {
        for (const char* name : {"observations", "actions", "rewards", "terminations", "truncations"}) {
            const std::string link = std::string("episode_2/") + name;
            expect_format_error(std::string("missing_") + name,
                                [&](hid_t f) { H5Ldelete(f, link.c_str(), H5P_DEFAULT); }, {link, "missing dataset"});
        }
    }
    SECTION("a group where a dataset belongs") {
        expect_format_error("group_obs",
                            [](hid_t f) {
                                H5Ldelete(f, "episode_0/observations", H5P_DEFAULT);
                                H5Gclose(H5Gcreate2(f, "episode_0/observations", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT));
                            },
                            {"episode_0/observations", "not a dataset"});
    }
    SECTION("wrong rank") {
        std::vector<float> v(28, 0.0f);
        expect_format_error("rank_obs",
                            [&](hid_t f) { replace_dataset(f, "episode_0/observations", {28}, H5T_NATIVE_FLOAT, v.data()); },
                            {"episode_0/observations", "rank 1, expected 2"});
        expect_format_error("rank_rewards",
                            [&](hid_t f) { replace_dataset(f, "episode_0/rewards", {6, 1}, H5T_NATIVE_FLOAT, v.data()); },
                            {"episode_0/rewards", "rank 2, expected 1"});
    }
    SECTION("T observations instead of T+1") {
        std::vector<float> v(24, 0.0f);
        expect_format_error("obs_rows",
                            [&](hid_t f) { replace_dataset(f, "episode_0/observations", {6, 4}, H5T_NATIVE_FLOAT, v.data()); },
                            {"episode_0/observations", "6 rows", "T+1 = 7"});
    }
    SECTION("per-step arrays of the wrong length") {
        std::vector<float> v(10, 0.0f);
        expect_format_error("rewards_len",
                            [&](hid_t f) { replace_dataset(f, "episode_1/rewards", {8}, H5T_NATIVE_FLOAT, v.data()); },
                            {"episode_1/rewards", "8 entries, expected 9"});
        std::vector<std::int8_t> b(10, 0);
        expect_format_error("trunc_len",
                            [&](hid_t f) { replace_dataset(f, "episode_1/truncations", {10}, H5T_NATIVE_INT8, b.data()); },
                            {"episode_1/truncations", "10 entries"});
    }
    SECTION("observation dims that differ between episodes or from the environment") {
        std::vector<float> v(50, 0.0f);
        expect_format_error("obs_dim",
                            [&](hid_t f) { replace_dataset(f, "episode_1/observations", {10, 5}, H5T_NATIVE_FLOAT, v.data()); },
                            {"episode_1/observations", "obs_dim 5, expected 4"});
        expect_format_error("act_dim",
                            [&](hid_t f) { replace_dataset(f, "episode_2/actions", {4, 3}, H5T_NATIVE_FLOAT, v.data()); },
                            {"episode_2/actions", "act_dim 3, expected 2"});
        expect_format_error("env_obs_dim", [](hid_t) {}, {"obs_dim", "environment has obs_dim 6"},
                            expect_dims(6, -1));
        expect_format_error("env_act_dim", [](hid_t) {}, {"act_dim", "environment has act_dim 1"},
                            expect_dims(-1, 1));
        // Without the root dims attribute the first episode is checked instead.
        expect_format_error("env_obs_dim_no_attr", [](hid_t f) { delete_attr(f, "/", "obs_dim"); },
                            {"episode_0/observations", "obs_dim 4, expected 6"}, expect_dims(6, -1));
        expect_format_error("env_name", [](hid_t) {}, {"env_name", "'point'", "'maze2d'"},
                            [] {
                                data::DemoLoadOptions o;
                                o.expected_env_name = "maze2d";
                                return o;
                            }());
    }
    SECTION("non-finite values") {
        const float nan = std::numeric_limits<float>::quiet_NaN();
        const float inf = std::numeric_limits<float>::infinity();
        expect_format_error("nan_obs", [&](hid_t f) { poke_float(f, "episode_1/observations", 13, nan); },
                            {"episode_1/observations", "NaN or inf"});
        expect_format_error("inf_act", [&](hid_t f) { poke_float(f, "episode_0/actions", 0, -inf); },
                            {"episode_0/actions", "NaN or inf"});
        expect_format_error("nan_rew", [&](hid_t f) { poke_float(f, "episode_2/rewards", 3, nan); },
                            {"episode_2/rewards", "NaN or inf"});
    }
    SECTION("wrong types and flag values") {
        std::vector<std::int32_t> ints(28, 1);
        expect_format_error("int_obs",
                            [&](hid_t f) { replace_dataset(f, "episode_0/observations", {7, 4}, H5T_NATIVE_INT32, ints.data()); },
                            {"episode_0/observations", "floating-point"});
        std::vector<std::int8_t> flags{0, 0, 2, 0, 0, 1};
        expect_format_error("flag_value",
                            [&](hid_t f) { replace_dataset(f, "episode_0/terminations", {6}, H5T_NATIVE_INT8, flags.data()); },
                            {"episode_0/terminations", "value 2 at step 2"});
        std::vector<float> floats(6, 0.0f);
        expect_format_error("float_flags",
                            [&](hid_t f) { replace_dataset(f, "episode_0/truncations", {6}, H5T_NATIVE_FLOAT, floats.data()); },
                            {"episode_0/truncations", "bools"});
    }
    SECTION("episode and root attributes that disagree with the data") {
        expect_format_error("ep_steps", [](hid_t f) { set_int_attr(f, "episode_1", "total_steps", 8); },
                            {"episode_1/total_steps", "is 8", "9 rows"});
        expect_format_error("ep_id", [](hid_t f) { set_int_attr(f, "episode_2", "id", 0); },
                            {"episode_2/id", "is 0, expected 2"});
        expect_format_error("ep_no_id", [](hid_t f) { delete_attr(f, "episode_0", "id"); },
                            {"episode_0/id", "missing attribute"});
        expect_format_error("root_steps", [](hid_t f) { set_int_attr(f, "/", "total_steps", 20); },
                            {"total_steps", "is 20", "19 steps"});
        expect_format_error("root_episodes", [](hid_t f) { set_int_attr(f, "/", "total_episodes", 4); },
                            {"total_episodes", "is 4", "3 episode groups"});
        expect_format_error("no_version", [](hid_t f) { delete_attr(f, "/", "minari_version"); },
                            {"minari_version", "missing"});
        expect_format_error("task_range", [](hid_t f) { set_int_attr(f, "episode_0", "task_id", 4); },
                            {"episode_0/task_id", "is 4", "only 4 tasks"});
        expect_format_error("neg_task", [](hid_t f) { set_int_attr(f, "episode_0", "task_id", -1); },
                            {"episode_0/task_id", ">= 0"});
        expect_format_error("neg_seed", [](hid_t f) { set_int_attr(f, "episode_0", "seed", -5); },
                            {"episode_0/seed", "negative"});
        expect_format_error("success_value", [](hid_t f) { set_int_attr(f, "episode_0", "success", 3); },
                            {"episode_0/success", "0 or 1"});
        expect_format_error("first_success_range", [](hid_t f) { set_int_attr(f, "episode_0", "first_success", 6); },
                            {"episode_0/first_success", "is 6", "outside [-1, 6)"});
        expect_format_error("first_success_unsuccessful",
                            [](hid_t f) {
                                set_int_attr(f, "episode_0", "success", 0);
                                set_int_attr(f, "episode_0", "first_success", 2);
                            },
                            {"episode_0/first_success", "success is false"});
    }
}

// [slow]: 260 loads, and HDF5 1.10 leaks internally after a metadata checksum
// failure, which the sanitizer run (fast tests only) would report as ours.
TEST_CASE("HDF5: no corrupted block crashes the reader or loads changed data", "[data][hdf5][slow]") {
    const fs::path p = temp_file("sweep.hdf5");
    const auto eps = sample_episodes();
    data::save_demos(p, eps, sample_meta());
    const auto bytes = read_bytes(p);
    const fs::path bad = temp_file("sweep_bad.hdf5");
    int rejected = 0, unchanged = 0;
    for (std::size_t off = 0; off < bytes.size(); off += 32) {
        auto c = bytes;
        for (std::size_t i = off; i < std::min(off + 32, c.size()); ++i) c[i] ^= 0x5a;
        write_bytes(bad, c);
        try {
            const auto f = data::load_demos<float>(bad);
            INFO("block at byte " << off << " loaded");
            REQUIRE(f.episodes.size() == eps.size());
            for (std::size_t e = 0; e < eps.size(); ++e) REQUIRE(f.episodes[e] == eps[e]);
            REQUIRE(f.metadata.task_names == sample_meta().task_names);
            ++unchanged;
        } catch (const FormatError&) {
            ++rejected;
        }
    }
    // Most blocks are metadata or arrays, all checksummed; the rest is padding.
    REQUIRE(rejected > 4 * unchanged);
    // After a metadata checksum failure HDF5 1.10 cannot shut down cleanly and
    // would print "infinite loop closing library" at exit (see docs/data.md).
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
}

TEST_CASE("HDF5: the same demos give the same bytes (no timestamps)", "[data][hdf5]") {
    const fs::path p = write_sample("times.hdf5");
    edit_file(p, [](hid_t f) {
        for (const char* obj : {"/", "episode_0", "episode_0/observations"}) {
            const hid_t o = H5Oopen(f, obj, H5P_DEFAULT);
            REQUIRE(o >= 0);
#if H5_VERSION_GE(1, 12, 0)
            H5O_info2_t info;
            REQUIRE(H5Oget_info3(o, &info, H5O_INFO_TIME) >= 0);
#else
            H5O_info_t info;
            REQUIRE(H5Oget_info2(o, &info, H5O_INFO_TIME) >= 0);
#endif
            INFO(obj);
            REQUIRE(info.mtime == 0);
            REQUIRE(info.ctime == 0);
            H5Oclose(o);
        }
    });
    const fs::path q = write_sample("times2.hdf5");
    REQUIRE(read_bytes(q) == read_bytes(write_sample("times.hdf5")));
}

TEST_CASE("HDF5: integer flags and a signed seed, as other writers store them, load", "[data][hdf5]") {
    const fs::path p = write_sample("compat.hdf5");
    std::vector<std::int64_t> flags{0, 0, 0, 0, 0, 1};
    edit_file(p, [&](hid_t f) {
        replace_dataset(f, "episode_0/terminations", {6}, H5T_NATIVE_INT64, flags.data());
        set_int_attr(f, "episode_0", "seed", 77);
        delete_attr(f, "episode_0", "success");
        delete_attr(f, "episode_0", "first_success");
        delete_attr(f, "episode_0", "task_id");
    });
    const auto d = data::load_demos<float>(p);
    REQUIRE(d.episodes[0].terminations() == std::vector<bool>{false, false, false, false, false, true});
    REQUIRE(d.episodes[0].seed() == 77);
    REQUIRE(d.episodes[0].task_id() == 0);
    REQUIRE_FALSE(d.episodes[0].success());
    REQUIRE(d.episodes[0].first_success() == -1);
    REQUIRE(d.episodes[1].first_success() == 4);  // recorded by push and kept by the file
}

TEST_CASE("HDF5: a dataset declaring 1e8 steps in a small file is a FormatError naming the file", "[data][hdf5]") {
    // Declared, not written: the file stays small, and the loader used to
    // size 1e8-step matrices from the claim (std::bad_alloc, no file name).
    const hsize_t T = 100'000'000;
    expect_format_error("huge_declared_t",
                        [&](hid_t f) {
                            replace_dataset(f, "episode_0/actions", {T, 2}, H5T_NATIVE_FLOAT, nullptr);
                            replace_dataset(f, "episode_0/observations", {T + 1, 4}, H5T_NATIVE_FLOAT, nullptr);
                            set_int_attr(f, "episode_0", "total_steps", static_cast<std::int64_t>(T));
                        },
                        {"episode_0/actions", "declares 200000000 values of 4 bytes", "can hold"});
    // Beyond the extent limit, whatever the file size.
    expect_format_error("huge_extent",
                        [&](hid_t f) {
                            replace_dataset(f, "episode_1/actions", {hsize_t{1} << 40, 2}, H5T_NATIVE_FLOAT, nullptr);
                        },
                        {"episode_1/actions", "declares an extent of 1099511627776"});
}

TEST_CASE("HDF5: a dataset declared but never written is a FormatError, not zeros", "[data][hdf5]") {
    for (const char* name : {"rewards", "observations"}) {
        const std::string link = std::string("episode_2/") + name;
        const std::vector<hsize_t> dims = std::string(name) == "rewards" ? std::vector<hsize_t>{4}
                                                                         : std::vector<hsize_t>{5, 4};
        INFO(link);
        expect_format_error(std::string("unwritten_") + name,
                            [&](hid_t f) { replace_dataset(f, link, dims, H5T_NATIVE_FLOAT, nullptr); },
                            {link, "never written"});
    }
    // Chunked, with one of its two chunks written.
    expect_format_error("partly_written",
                        [](hid_t f) {
                            REQUIRE(H5Ldelete(f, "episode_2/rewards", H5P_DEFAULT) >= 0);
                            const hsize_t n = 4, chunk = 2, start = 0;
                            const hid_t space = H5Screate_simple(1, &n, nullptr);
                            const hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
                            REQUIRE(H5Pset_chunk(dcpl, 1, &chunk) >= 0);
                            const hid_t d = H5Dcreate2(f, "episode_2/rewards", H5T_NATIVE_FLOAT, space, H5P_DEFAULT,
                                                       dcpl, H5P_DEFAULT);
                            REQUIRE(d >= 0);
                            const float half[2] = {1.f, 2.f};
                            const hid_t mem = H5Screate_simple(1, &chunk, nullptr);
                            REQUIRE(H5Sselect_hyperslab(space, H5S_SELECT_SET, &start, nullptr, &chunk, nullptr) >= 0);
                            REQUIRE(H5Dwrite(d, H5T_NATIVE_FLOAT, mem, space, H5P_DEFAULT, half) >= 0);
                            H5Sclose(mem);
                            H5Dclose(d);
                            H5Pclose(dcpl);
                            H5Sclose(space);
                        },
                        {"episode_2/rewards", "only partly written: 1 of 2 chunks"});
}

TEST_CASE("HDF5: a negative or zero root obs_dim or act_dim is rejected", "[data][hdf5]") {
    for (const std::int64_t v : {std::int64_t{-3}, std::int64_t{0}}) {
        expect_format_error("negative_obs_dim", [&](hid_t f) { set_int_attr(f, "/", "obs_dim", v); },
                            {"/obs_dim", "must be >= 1, got " + std::to_string(v)});
        expect_format_error("negative_act_dim", [&](hid_t f) { set_int_attr(f, "/", "act_dim", v); },
                            {"/act_dim", "must be >= 1, got " + std::to_string(v)}, expect_dims(4, 2));
    }
}

TEST_CASE("HDF5: a demo save that fails on write names the reason and keeps the previous file",
          "[data][hdf5][fault]") {
    const fs::path p = write_sample("full_disk.hdf5");
    const auto before = read_bytes(p);
    std::vector<data::Trajectory<float>> many;
    for (int k = 0; k < 40; ++k) many.push_back(make_trajectory<float>(50, k % 2, static_cast<std::uint64_t>(k)));
    const auto r = mpirl_test::run_with_file_size_limit(static_cast<rlim_t>(before.size()), [&] {
        try {
            data::DemoSaveOptions o;
            o.overwrite = true;
            data::save_demos(p, many, sample_meta(), o);
        } catch (const IoError& e) {
            return std::string(e.what());
        }
        return std::string("no error");
    });
    REQUIRE(r.exit_code == 0);
    CHECK(r.text == "save_demos: failed writing '" + p.string() + ".tmp': File too large");
    CHECK(read_bytes(p) == before);
    CHECK_FALSE(fs::exists(p.string() + ".tmp"));
    CHECK(data::load_demos<float>(p).episodes.size() == 3);
}

// Writes the file that tests/data/check_h5py.py reads with h5py (the ctest
// "data: h5py reads mpirl demo files" passes the path in MPIRL_H5PY_FILE).
// The values follow formulas the script recomputes.
TEST_CASE("HDF5: file for the h5py check", "[data][hdf5][h5py]") {
    const char* env = std::getenv("MPIRL_H5PY_FILE");
    const fs::path p = env ? fs::path(env) : temp_file("h5py_check.hdf5");
    std::vector<data::Trajectory<float>> eps;
    for (Index e = 0; e < 2; ++e) {
        const Index T = 5 + 2 * e;
        MatrixF obs(3, T + 1);
        for (Index t = 0; t <= T; ++t)
            for (Index i = 0; i < 3; ++i) obs(i, t) = static_cast<float>(100 * e + 10 * t + i) + 0.25f;
        MatrixF act(2, T);
        for (Index t = 0; t < T; ++t)
            for (Index j = 0; j < 2; ++j) act(j, t) = static_cast<float>(-(t + j)) * 0.5f;
        VectorF rew(T);
        for (Index t = 0; t < T; ++t) rew(t) = static_cast<float>(t) * 0.125f;
        std::vector<bool> term(static_cast<std::size_t>(T), false), trunc(static_cast<std::size_t>(T), false);
        (e == 0 ? term : trunc).back() = true;
        eps.emplace_back(obs, act, rew, term, trunc, e == 0, 1 - e, e == 0 ? 123u : (1ULL << 63) + 5);
    }
    data::DemoFileMetadata meta;
    meta.dataset_id = "point-h5py-v0";
    meta.env_name = "point";
    meta.task_names = {"left", "right"};
    data::save_demos(p, eps, meta, data::DemoSaveOptions{.overwrite = true});
    const auto back = data::load_demos<float>(p);
    REQUIRE(back.episodes[0] == eps[0]);
    REQUIRE(back.episodes[1] == eps[1]);
}
