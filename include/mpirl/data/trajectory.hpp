// mpirl/data/trajectory.hpp
// One recorded episode (a demonstration or a rollout) in Minari's episode
// layout: T+1 observations, T actions, rewards, terminations, truncations.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "mpirl/core/environment.hpp"
#include "mpirl/core/error.hpp"
#include "mpirl/core/types.hpp"

namespace mpirl::data {

/// One episode: observations s_0..s_T (obs_dim x (T+1), the initial and the
/// final observation included, as in Minari), actions a_0..a_{T-1}
/// (act_dim x T), and per step the environment's reward, termination and
/// truncation flags.
///
/// The rewards are the environment's true rewards. They are kept so that a
/// file round-trips to Minari and for logging; no IRL method reads them.
/// `success` is latched: true if the task's success condition held after any
/// step; `first_success` is the first step t whose result reported it (the
/// success holds in observation t + 1), -1 if none or not recorded. `task_id` is the environment task the episode was recorded in, and
/// `seed` the seed of the Rng the episode was reset (and, for collected
/// demos, acted) with, so `Rng(seed)` replays it.
///
/// Recording: `begin(obs0)` then `push(action, step_result)` per step.
/// Storage grows geometrically, so recording T steps costs O(T) copies in
/// total; accessors return views of the first T (+1) columns, and
/// `shrink_to_fit()` drops the spare capacity once recording is done.
template <class S = float>
class Trajectory {
public:
    using Scalar = S;

    Trajectory() = default;

    /// A complete episode from its arrays; throws ShapeError naming the field
    /// if the sizes disagree (observations must have one more column than
    /// actions; rewards, terminations and truncations one entry per action).
    Trajectory(Matrix<S> observations, Matrix<S> actions, Vector<S> rewards, std::vector<bool> terminations,
               std::vector<bool> truncations, bool success = false, Index task_id = 0, std::uint64_t seed = 0)
        : obs_(std::move(observations)),
          act_(std::move(actions)),
          rew_(std::move(rewards)),
          term_(std::move(terminations)),
          trunc_(std::move(truncations)),
          success_(success),
          task_id_(task_id),
          seed_(seed) {
        if (obs_.cols() < 1 || obs_.rows() < 1)
            throw ShapeError("Trajectory: observations must have at least one row and one column (s_0), got " +
                             mpirl::detail::shape_string(obs_.rows(), obs_.cols()));
        steps_ = obs_.cols() - 1;
        act_dim_ = act_.rows();
        check_shape(act_, -1, steps_, "Trajectory: actions (one column per step, observations have T+1 columns)");
        check_shape(rew_, steps_, 1, "Trajectory: rewards (one per step)");
        if (static_cast<Index>(term_.size()) != steps_)
            throw ShapeError("Trajectory: terminations has " + std::to_string(term_.size()) + " entries, expected " +
                             std::to_string(steps_) + " (one per step)");
        if (static_cast<Index>(trunc_.size()) != steps_)
            throw ShapeError("Trajectory: truncations has " + std::to_string(trunc_.size()) + " entries, expected " +
                             std::to_string(steps_) + " (one per step)");
        if (task_id_ < 0) throw InvalidArgument("Trajectory: task id must be >= 0, got " + std::to_string(task_id_));
    }

    // ---- recording ----

    /// Starts (or restarts) recording from the initial observation s_0,
    /// discarding any recorded steps (task id and seed are kept).
    /// `act_dim` may be given now or is fixed by the first push.
    template <class Derived>
    void begin(const Eigen::MatrixBase<Derived>& obs0, Index act_dim = -1) {
        if (obs0.cols() != 1 || obs0.rows() < 1)
            throw ShapeError("Trajectory::begin: initial observation must be a non-empty column vector, got " +
                             mpirl::detail::shape_string(obs0.rows(), obs0.cols()));
        if (!obs0.allFinite()) throw NumericError("Trajectory::begin: initial observation contains NaN or inf");
        obs_.resize(obs0.rows(), kInitialCapacity + 1);
        obs_.col(0) = obs0;
        act_dim_ = act_dim;
        act_.resize(act_dim > 0 ? act_dim : 0, act_dim > 0 ? kInitialCapacity : 0);
        rew_.resize(kInitialCapacity);
        term_.clear();
        trunc_.clear();
        steps_ = 0;
        success_ = false;
        first_success_ = -1;
    }

    /// Appends one step: the action taken in the last observation and what
    /// the environment returned. Throws StateError before `begin` or after a
    /// terminated/truncated step, ShapeError on a wrong-sized action or
    /// observation, NumericError on a NaN or infinity.
    template <class Derived>
    void push(const Eigen::MatrixBase<Derived>& action, const StepResult<S>& result) {
        if (obs_.cols() == 0) throw StateError("Trajectory::push: call begin(obs0) first");
        if (ended())
            throw StateError("Trajectory::push: the episode ended at step " + std::to_string(steps_ - 1) +
                             " (terminated or truncated); begin a new one");
        if (act_dim_ < 0) {
            if (action.rows() < 1) throw ShapeError("Trajectory::push: action must not be empty");
            act_dim_ = action.rows();
            act_.resize(act_dim_, obs_.cols() - 1);
        }
        const std::string where = "Trajectory::push (step " + std::to_string(steps_) + ")";
        if (action.rows() != act_dim_ || action.cols() != 1)
            throw ShapeError(where + ": action must be " + mpirl::detail::shape_string(act_dim_, 1) + ", got " +
                             mpirl::detail::shape_string(action.rows(), action.cols()));
        if (result.obs.size() != obs_.rows())
            throw ShapeError(where + ": observation has " + std::to_string(result.obs.size()) + " entries, expected " +
                             std::to_string(obs_.rows()));
        if (!action.allFinite()) throw NumericError(where + ": action contains NaN or inf");
        if (!result.obs.allFinite()) throw NumericError(where + ": observation contains NaN or inf");
        check_finite_scalar(result.reward, where + ": reward");
        if (steps_ + 2 > obs_.cols()) grow(2 * (steps_ + 1));
        act_.col(steps_) = action;
        obs_.col(steps_ + 1) = result.obs;
        rew_(steps_) = result.reward;
        term_.push_back(result.terminated);
        trunc_.push_back(result.truncated);
        if (result.success && first_success_ < 0) first_success_ = steps_;
        success_ = success_ || result.success;
        ++steps_;
    }

    /// Reserves room for `steps` steps without reallocating while recording.
    void reserve(Index steps) {
        if (obs_.cols() == 0) throw StateError("Trajectory::reserve: call begin(obs0) first");
        if (steps + 1 > obs_.cols()) grow(steps);
        term_.reserve(static_cast<std::size_t>(steps));
        trunc_.reserve(static_cast<std::size_t>(steps));
    }

    /// Releases the spare capacity left by recording.
    void shrink_to_fit() {
        if (obs_.cols() == steps_ + 1 || obs_.cols() == 0) return;
        Matrix<S> o = obs_.leftCols(steps_ + 1);
        Matrix<S> a = act_.leftCols(steps_);
        Vector<S> r = rew_.head(steps_);
        obs_.swap(o);
        act_.swap(a);
        rew_.swap(r);
        term_.shrink_to_fit();
        trunc_.shrink_to_fit();
    }

    // ---- access ----

    /// Number of steps T (actions); there are T+1 observations.
    Index length() const { return steps_; }
    /// True before `begin` (or for a default-constructed trajectory).
    bool empty_record() const { return obs_.cols() == 0; }
    Index obs_dim() const { return obs_.rows(); }
    /// 0 until the first action is known.
    Index act_dim() const { return act_dim_ < 0 ? 0 : act_dim_; }

    /// obs_dim x (T+1).
    Eigen::Ref<const Matrix<S>> observations() const { return obs_.leftCols(obs_.cols() == 0 ? 0 : steps_ + 1); }
    /// act_dim x T.
    Eigen::Ref<const Matrix<S>> actions() const { return act_.leftCols(steps_); }
    /// T environment rewards (never read by IRL methods).
    Eigen::Ref<const Vector<S>> rewards() const { return rew_.head(steps_); }
    const std::vector<bool>& terminations() const { return term_; }
    const std::vector<bool>& truncations() const { return trunc_; }

    /// Observation s_t, t in [0, T].
    Eigen::Ref<const Vector<S>> observation(Index t) const {
        check_index(t, steps_ + 1, "observation");
        return obs_.col(t);
    }
    /// Action a_t, t in [0, T).
    Eigen::Ref<const Vector<S>> action(Index t) const {
        check_index(t, steps_, "action");
        return act_.col(t);
    }

    /// True once the last recorded step terminated or was truncated.
    bool ended() const { return steps_ > 0 && (term_.back() || trunc_.back()); }
    bool success() const { return success_; }
    /// The first step whose result reported success, or -1 (none, or an
    /// episode built from arrays or read from a file without the field).
    Index first_success() const { return first_success_; }
    Index task_id() const { return task_id_; }
    std::uint64_t seed() const { return seed_; }

    void set_success(bool s) { success_ = s; }
    /// Sets first_success(): -1, or a step in [0, length()) (then success() too).
    void set_first_success(Index t) {
        if (t < -1 || t >= steps_)
            throw InvalidArgument("Trajectory::set_first_success: step " + std::to_string(t) + " outside [-1, " +
                                  std::to_string(steps_) + ")");
        first_success_ = t;
        if (t >= 0) success_ = true;
    }
    void set_task_id(Index task) {
        if (task < 0) throw InvalidArgument("Trajectory::set_task_id: task id must be >= 0, got " + std::to_string(task));
        task_id_ = task;
    }
    void set_seed(std::uint64_t seed) { seed_ = seed; }

    /// The same episode with another scalar type (e.g. double env, float file).
    template <class T>
    Trajectory<T> cast() const {
        Trajectory<T> out(observations().template cast<T>(), actions().template cast<T>(),
                          rewards().template cast<T>(), term_, trunc_, success_, task_id_, seed_);
        out.set_first_success(first_success_);
        return out;
    }

    /// Checks shapes and values; `where` names the episode in messages
    /// (e.g. "demo 3"). Throws ShapeError or NumericError naming the field.
    void validate(const std::string& where = "trajectory") const {
        if (obs_.cols() == 0 || obs_.rows() == 0) throw ShapeError(where + ": observations are empty (no s_0)");
        if (steps_ > 0 && act_dim_ <= 0) throw ShapeError(where + ": actions have no rows");
        if (static_cast<Index>(term_.size()) != steps_ || static_cast<Index>(trunc_.size()) != steps_)
            throw ShapeError(where + ": terminations/truncations must have one entry per step (" +
                             std::to_string(steps_) + ")");
        if (!observations().allFinite()) throw NumericError(where + ": observations contain NaN or inf");
        if (!actions().allFinite()) throw NumericError(where + ": actions contain NaN or inf");
        if (!rewards().allFinite()) throw NumericError(where + ": rewards contain NaN or inf");
        if (task_id_ < 0) throw InvalidArgument(where + ": negative task id");
    }

    /// Exact equality of every array and field (used to test round trips).
    friend bool operator==(const Trajectory& a, const Trajectory& b) {
        return a.steps_ == b.steps_ && a.obs_dim() == b.obs_dim() && a.act_dim() == b.act_dim() &&
               a.observations() == b.observations() && a.actions() == b.actions() && a.rewards() == b.rewards() &&
               a.term_ == b.term_ && a.trunc_ == b.trunc_ && a.success_ == b.success_ &&
               a.first_success_ == b.first_success_ && a.task_id_ == b.task_id_ && a.seed_ == b.seed_;
    }

private:
    static constexpr Index kInitialCapacity = 64;

    static void check_index(Index t, Index n, const char* what) {
        if (t < 0 || t >= n)
            throw InvalidArgument(std::string("Trajectory::") + what + ": index " + std::to_string(t) +
                                  " out of range [0, " + std::to_string(n) + ")");
    }

    // Reallocates to room for at least `steps` steps, keeping what is recorded.
    void grow(Index steps) {
        steps = std::max(steps, steps_ + 1);
        Matrix<S> o(obs_.rows(), steps + 1);
        o.leftCols(steps_ + 1) = obs_.leftCols(steps_ + 1);
        obs_.swap(o);
        Matrix<S> a(act_.rows(), steps);
        a.leftCols(steps_) = act_.leftCols(steps_);
        act_.swap(a);
        Vector<S> r(steps);
        r.head(steps_) = rew_.head(steps_);
        rew_.swap(r);
    }

    Matrix<S> obs_;   // obs_dim x capacity+1; the first steps_+1 columns are valid
    Matrix<S> act_;   // act_dim x capacity
    Vector<S> rew_;   // capacity
    std::vector<bool> term_;
    std::vector<bool> trunc_;
    Index steps_ = 0;
    Index act_dim_ = -1;
    bool success_ = false;
    Index first_success_ = -1;
    Index task_id_ = 0;
    std::uint64_t seed_ = 0;
};

}  // namespace mpirl::data
