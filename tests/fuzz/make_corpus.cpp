// Writes the seed corpora of the fuzz targets (tests/fuzz/corpus/<target>/)
// with the library itself: valid files of every kind the targets load, and
// crafted ones that break one rule each, so that mutations start next to
// every check. Usage: mpirl_fuzz_make_corpus <corpus folder>
#include "fuzz_common.hpp"

#include <mpirl/core/reward_model.hpp>
#include <mpirl/data/hdf5.hpp>
#include <mpirl/rl/checkpoint.hpp>

#include <hdf5.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

namespace fs = std::filesystem;
using namespace mpirl;

namespace {

std::vector<unsigned char> read_all(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}
void write_all(const fs::path& p, const std::vector<unsigned char>& b) {
    std::ofstream(p, std::ios::binary | std::ios::trunc)
        .write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}
void check(bool ok, const std::string& what) {
    if (!ok) throw std::runtime_error("make_corpus: " + what);
}

// ------------------------------------------------------------------ archives

void archive_corpus(const fs::path& dir) {
    fs::create_directories(dir);
    ArchiveWriter w;
    fuzz::write_sample(w);
    w.save(dir / "sample.bin", "MPIRLTST", 1);

    const fuzz::Env env;
    EnvironmentReward<float> reward;
    Rng rng(2);
    rl::Ppo<float> agent(env.obs_dim(), env.act_dim(), fuzz::ppo_config(), rng);
    rl::VecEnv<fuzz::Env> vec(env, fuzz::kNumEnvs);
    agent.learn(vec, {128, 16}, reward, rng);  // finished and pending episodes, normaliser statistics
    rl::save_training_state(dir / "training_state.bin", agent, vec, rng);

    // Edge cases of the header: empty, short, header only, future version.
    const auto good = read_all(dir / "sample.bin");
    write_all(dir / "empty.bin", {});
    write_all(dir / "short.bin", {good.begin(), good.begin() + 19});
    write_all(dir / "header_only.bin", {good.begin(), good.begin() + 28});
    auto future = good;
    future[8] = 9;
    write_all(dir / "future_version.bin", future);
}

void agents_corpus(const fs::path& dir) {
    fs::create_directories(dir);
    const fuzz::Env env;
    EnvironmentReward<float> reward;
    Rng rng(4);
    rl::Ppo<float> ppo(env.obs_dim(), env.act_dim(), fuzz::ppo_config(), rng);
    rl::VecEnv<fuzz::Env> vec(env, fuzz::kNumEnvs);
    ppo.learn(vec, {64, 16}, reward, rng);
    ppo.save(dir / "ppo.bin");
    rl::Sac<float> sac(env.obs_dim(), env.act_dim(), fuzz::sac_config(), rng);
    rl::VecEnv<fuzz::Env> vec2(env, fuzz::kNumEnvs);
    sac.learn(vec2, 48, reward, rng);  // past learning_starts: a full buffer, moved optimisers
    sac.save(dir / "sac.bin");
    rl::Sac<float> fresh(env.obs_dim(), env.act_dim(), fuzz::sac_config(), rng);
    fresh.save(dir / "sac_empty_buffer.bin");
}

// ------------------------------------------------------------------ demo files

data::Trajectory<float> episode(Index T, Index task, std::uint64_t seed) {
    MatrixF obs(4, T + 1), act(2, T);
    VectorF rew(T);
    Rng rng(seed);
    rng.fill_uniform(obs, -1, 1);
    rng.fill_uniform(act, -1, 1);
    for (Index t = 0; t < T; ++t) rew(t) = -0.1f * static_cast<float>(t);
    std::vector<bool> term(static_cast<std::size_t>(T), false), trunc(static_cast<std::size_t>(T), false);
    term.back() = true;
    return data::Trajectory<float>(obs, act, rew, term, trunc, true, task, seed);
}

/// Opens a copy of `src` read-write to break one rule in it.
struct Edit {
    hid_t file;
    Edit(const fs::path& src, const fs::path& dst) {
        fs::copy_file(src, dst, fs::copy_options::overwrite_existing);
        file = H5Fopen(dst.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
        check(file >= 0, "cannot open " + dst.string());
    }
    ~Edit() { H5Fclose(file); }
    void set_i64(const char* obj, const char* name, std::int64_t v) const {
        const hid_t o = H5Oopen(file, obj, H5P_DEFAULT);
        if (H5Aexists(o, name) > 0) H5Adelete(o, name);
        const hid_t space = H5Screate(H5S_SCALAR);
        const hid_t a = H5Acreate2(o, name, H5T_STD_I64LE, space, H5P_DEFAULT, H5P_DEFAULT);
        check(a >= 0 && H5Awrite(a, H5T_NATIVE_INT64, &v) >= 0, std::string("attribute ") + name);
        H5Aclose(a);
        H5Sclose(space);
        H5Oclose(o);
    }
    void remove_attr(const char* obj, const char* name) const {
        const hid_t o = H5Oopen(file, obj, H5P_DEFAULT);
        check(H5Adelete(o, name) >= 0, std::string("delete ") + name);
        H5Oclose(o);
    }
    /// Replaces dataset `path` with one of `rank` dims of `type`; `data`
    /// null: declared but never written.
    void dataset(const char* path, int rank, const hsize_t* dims, hid_t type, const void* data) const {
        if (H5Lexists(file, path, H5P_DEFAULT) > 0) H5Ldelete(file, path, H5P_DEFAULT);
        const hid_t space = H5Screate_simple(rank, dims, nullptr);
        const hid_t d = H5Dcreate2(file, path, type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
        check(d >= 0, std::string("dataset ") + path);
        if (data) check(H5Dwrite(d, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) >= 0, std::string("write ") + path);
        H5Dclose(d);
        H5Sclose(space);
    }
};

void demos_corpus(const fs::path& dir) {
    fs::create_directories(dir);
    data::DemoFileMetadata meta;
    meta.env_name = "point-goal";
    const fs::path valid = dir / "valid.hdf5";
    data::save_demos(valid, std::vector<data::Trajectory<float>>{episode(3, 0, 1), episode(2, 1, 2)}, meta,
               data::DemoSaveOptions{.overwrite = true});
    meta.task_names = {"left", "right"};
    data::save_demos(dir / "valid_task_names.hdf5", std::vector<data::Trajectory<float>>{episode(1, 1, 3)}, meta,
               data::DemoSaveOptions{.overwrite = true});
    std::vector<data::Trajectory<double>> doubles{data::Trajectory<double>(
        MatrixD::Zero(4, 3), MatrixD::Ones(2, 2), VectorD::Zero(2), {false, true}, {false, false})};
    data::save_demos(dir / "valid_double.hdf5", doubles, data::DemoFileMetadata{}, data::DemoSaveOptions{.overwrite = true});

    const hsize_t two[2] = {3, 4}, one = 3, steps2[2] = {3, 2};
    const float nan3[3] = {0, std::numeric_limits<float>::quiet_NaN(), 0};
    const std::int64_t flags[3] = {0, 2, 1};
    const std::vector<float> obs(16, 0.5f);
    Edit(valid, dir / "bad_total_episodes.hdf5").set_i64("/", "total_episodes", 3);
    Edit(valid, dir / "bad_total_steps.hdf5").set_i64("/episode_0", "total_steps", 99);
    Edit(valid, dir / "bad_obs_dim.hdf5").set_i64("/", "obs_dim", -1);
    Edit(valid, dir / "bad_task_id.hdf5").set_i64("/episode_1", "task_id", -2);
    Edit(valid, dir / "missing_attr.hdf5").remove_attr("/", "minari_version");
    Edit(valid, dir / "bad_obs_rows.hdf5").dataset("/episode_0/observations", 2, two, H5T_IEEE_F32LE, obs.data());
    Edit(valid, dir / "bad_rank.hdf5").dataset("/episode_0/actions", 1, &one, H5T_IEEE_F32LE, nan3);
    Edit(valid, dir / "nan_rewards.hdf5").dataset("/episode_0/rewards", 1, &one, H5T_IEEE_F32LE, nan3);
    Edit(valid, dir / "int_flags.hdf5").dataset("/episode_0/terminations", 1, &one, H5T_STD_I64LE, flags);
    Edit(valid, dir / "unwritten.hdf5").dataset("/episode_0/actions", 2, steps2, H5T_IEEE_F32LE, nullptr);
    write_all(dir / "not_hdf5.hdf5", {'n', 'o', 't', ' ', 'h', 'd', 'f', '5'});
}

// ------------------------------------------------------------------ command lines

void runner_corpus(const fs::path& dir) {
    fs::create_directories(dir);
    const std::vector<std::pair<std::string, std::string>> lines = {
        {"defaults", ""},
        {"maze", "--env maze2d --layout umaze --methods mpirl,bc --seeds 2 --steps 1000 --eval-interval 500"},
        {"block", "--env block-stacking --target purple_on_blue --pool-tasks 0,1 --pool-demos 5"},
        {"tabletop", "--env tabletop --target door-open --methods bc,sqil --sqil-steps 500"},
        {"vary", "--vary target-demos=1,2 --vary-labels one,two --methods bc --fresh-run target-demos-one/bc/seed0"},
        {"vary_pool", "--vary pool-tasks=1,2/3 --methods mpirl-disc-only"},
        {"ppo", "--ppo-log-std-mode state --ppo-init-log-std -1 --ppo-action tanh --ppo-adv-norm rollout "
                "--ppo-lr-schedule halving --ppo-sigma-anneal 0.5 --ppo-bc-coef 0.1 --ppo-bc-decay 0.9"},
        {"ppo_kl", "--ppo-adaptive-kl 0.01 --ppo-adaptive-lr-start 0.001 --ppo-adaptive-lr-max 0.01 "
                   "--ppo-ref-kl 0.1 --ppo-ref-kl-decay 0.5 --ppo-truncation-bootstrap --ppo-gamma 0.99"},
        {"seeds", "--first-seed 2147483640 --seeds 9 --jobs 3 --horizon 10 --no-pool"},
        {"bad", "--methods bc,,gail --steps -5 --fresh-run"},
        {"help", "--help"},
    };
    for (const auto& [name, text] : lines) {
        std::ofstream out(dir / (name + ".txt"), std::ios::trunc);
        out << text;
    }
}

}  // namespace

int main(int argc, char** argv) try {
    if (argc != 2) {
        std::fprintf(stderr, "usage: %s <corpus folder>\n", argv[0]);
        return 2;
    }
    const fs::path root = argv[1];
    archive_corpus(root / "fuzz_archive");
    agents_corpus(root / "fuzz_agents");
    demos_corpus(root / "fuzz_demos");
    runner_corpus(root / "fuzz_runner");
    return 0;
} catch (const std::exception& e) {
    std::fprintf(stderr, "make_corpus: %s\n", e.what());
    return 1;
}
