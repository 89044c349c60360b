// mpirl/data/dataset.hpp
// Demonstration datasets: the demos of one task (TaskDataset) and of several
// tasks (MultiTaskDataset, the paper's D_multi), with seeded sampling.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cstdint>
#include <iterator>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/reward_model.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/data/trajectory.hpp"

namespace mpirl::data {

/// A batch of state-action pairs, one sample per column.
template <class S>
struct PairBatch {
    Matrix<S> obs;  ///< obs_dim x n
    Matrix<S> act;  ///< act_dim x n
};

/// The demos of one task. Every demo has at least one step and the same
/// observation and action sizes; the task id is that of the demos (fixed by
/// the constructor or by the first demo added). Sampling draws from an
/// explicit Rng, so one seed gives one sequence of batches.
/// The order of demos is the insertion (file) order: the few-shot target set
/// is `take(n)`, the first n demos.
template <class S = float>
class TaskDataset {
public:
    using Scalar = S;

    TaskDataset() = default;
    /// An empty dataset that accepts only demos of `task_id`.
    explicit TaskDataset(Index task_id) : task_id_(task_id) {
        if (task_id < 0) throw InvalidArgument("TaskDataset: task id must be >= 0, got " + std::to_string(task_id));
    }
    explicit TaskDataset(std::vector<Trajectory<S>> demos) {
        for (auto& d : demos) add(std::move(d));
    }

    /// Appends a demo after validating it. Throws ShapeError naming the demo
    /// index and both sizes if its dims differ from the dataset's,
    /// InvalidArgument if it has no steps or belongs to another task,
    /// NumericError if it holds a non-finite value.
    void add(Trajectory<S> demo) {
        const Index index = size();
        const std::string where = "TaskDataset: demo " + std::to_string(index);
        demo.validate(where);
        if (demo.length() == 0) throw InvalidArgument(where + " has no steps");
        if (task_id_ >= 0 && demo.task_id() != task_id_)
            throw InvalidArgument(where + " belongs to task " + std::to_string(demo.task_id()) +
                                  ", but this dataset holds task " + std::to_string(task_id_));
        if (!demos_.empty()) {
            if (demo.obs_dim() != obs_dim())
                throw ShapeError(where + " has obs_dim " + std::to_string(demo.obs_dim()) + ", but the dataset has " +
                                 std::to_string(obs_dim()));
            if (demo.act_dim() != act_dim())
                throw ShapeError(where + " has act_dim " + std::to_string(demo.act_dim()) + ", but the dataset has " +
                                 std::to_string(act_dim()));
        }
        task_id_ = demo.task_id();
        demo.shrink_to_fit();
        offsets_.push_back(transitions_);
        transitions_ += demo.length();
        demos_.push_back(std::move(demo));
    }

    Index size() const { return static_cast<Index>(demos_.size()); }
    Index num_demos() const { return size(); }
    bool empty() const { return demos_.empty(); }
    /// Total number of (s, a) pairs over all demos.
    Index num_transitions() const { return transitions_; }
    /// 0 while empty.
    Index obs_dim() const { return demos_.empty() ? 0 : demos_.front().obs_dim(); }
    Index act_dim() const { return demos_.empty() ? 0 : demos_.front().act_dim(); }
    /// The task of the demos; -1 for an empty dataset built without one.
    Index task_id() const { return task_id_; }

    const std::vector<Trajectory<S>>& demos() const { return demos_; }
    const Trajectory<S>& demo(Index i) const {
        if (i < 0 || i >= size())
            throw InvalidArgument("TaskDataset::demo: index " + std::to_string(i) + " out of range [0, " +
                                  std::to_string(size()) + ")");
        return demos_[static_cast<std::size_t>(i)];
    }
    const Trajectory<S>& operator[](Index i) const { return demo(i); }

    /// Fraction of demos whose success flag is set (0 when empty).
    double success_rate() const {
        if (demos_.empty()) return 0.0;
        const auto n = std::count_if(demos_.begin(), demos_.end(), [](const auto& d) { return d.success(); });
        return static_cast<double>(n) / static_cast<double>(demos_.size());
    }

    /// The first n demos (the few-shot target set is the first n of a file).
    TaskDataset take(Index n) const {
        check_count(n, "take");
        TaskDataset out(task_id_ >= 0 ? TaskDataset(task_id_) : TaskDataset());
        for (Index i = 0; i < n; ++i) out.add(demos_[static_cast<std::size_t>(i)]);
        return out;
    }

    /// (first n demos, the remaining demos).
    std::pair<TaskDataset, TaskDataset> split(Index n) const {
        check_count(n, "split");
        TaskDataset head = take(n);
        TaskDataset tail(task_id_ >= 0 ? TaskDataset(task_id_) : TaskDataset());
        for (Index i = n; i < size(); ++i) tail.add(demos_[static_cast<std::size_t>(i)]);
        return {std::move(head), std::move(tail)};
    }

    // ---- sampling (StateError when empty) ----

    /// Index of a demo drawn uniformly.
    Index sample_demo_index(Rng& rng) const {
        require_nonempty("sample_demo");
        return rng.index(size());
    }
    /// A whole demo drawn uniformly.
    const Trajectory<S>& sample_demo(Rng& rng) const { return demos_[static_cast<std::size_t>(sample_demo_index(rng))]; }

    /// n (s_t, a_t) pairs drawn uniformly over all transitions (with
    /// replacement), so long demos contribute in proportion to their length.
    PairBatch<S> sample_pairs(Index n, Rng& rng) const {
        require_nonempty("sample_pairs");
        check_batch(n, "sample_pairs");
        PairBatch<S> b{Matrix<S>(obs_dim(), n), Matrix<S>(act_dim(), n)};
        for (Index k = 0; k < n; ++k) {
            const auto [d, t] = locate(rng.index(transitions_));
            b.obs.col(k) = d->observations().col(t);
            b.act.col(k) = d->actions().col(t);
        }
        return b;
    }

    /// n (s_t, a_t, s_{t+1}) transitions drawn uniformly (with replacement).
    TransitionBatch<S> sample_transitions(Index n, Rng& rng) const {
        require_nonempty("sample_transitions");
        check_batch(n, "sample_transitions");
        TransitionBatch<S> b{Matrix<S>(obs_dim(), n), Matrix<S>(act_dim(), n), Matrix<S>(obs_dim(), n),
                             Vector<S>(n)};
        for (Index k = 0; k < n; ++k) {
            const auto [d, t] = locate(rng.index(transitions_));
            b.obs.col(k) = d->observations().col(t);
            b.act.col(k) = d->actions().col(t);
            b.next_obs.col(k) = d->observations().col(t + 1);
            b.env_reward(k) = d->rewards()(t);
        }
        return b;
    }

    /// Every (s_t, a_t) pair, demo after demo in order.
    PairBatch<S> all_pairs() const {
        require_nonempty("all_pairs");
        PairBatch<S> b{Matrix<S>(obs_dim(), transitions_), Matrix<S>(act_dim(), transitions_)};
        for (std::size_t i = 0; i < demos_.size(); ++i) {
            const Index T = demos_[i].length();
            b.obs.middleCols(offsets_[i], T) = demos_[i].observations().leftCols(T);
            b.act.middleCols(offsets_[i], T) = demos_[i].actions();
        }
        return b;
    }

    /// Every (s_t, a_t, s_{t+1}) transition, demo after demo in order.
    TransitionBatch<S> all_transitions() const {
        require_nonempty("all_transitions");
        TransitionBatch<S> b{Matrix<S>(obs_dim(), transitions_), Matrix<S>(act_dim(), transitions_),
                             Matrix<S>(obs_dim(), transitions_), Vector<S>(transitions_)};
        for (std::size_t i = 0; i < demos_.size(); ++i) {
            const Index T = demos_[i].length();
            b.obs.middleCols(offsets_[i], T) = demos_[i].observations().leftCols(T);
            b.act.middleCols(offsets_[i], T) = demos_[i].actions();
            b.next_obs.middleCols(offsets_[i], T) = demos_[i].observations().rightCols(T);
            b.env_reward.segment(offsets_[i], T) = demos_[i].rewards();
        }
        return b;
    }

private:
    void require_nonempty(const char* what) const {
        if (demos_.empty())
            throw StateError("TaskDataset::" + std::string(what) + ": the dataset" +
                             (task_id_ >= 0 ? " of task " + std::to_string(task_id_) : std::string()) +
                             " has no demos to sample from");
    }
    static void check_batch(Index n, const char* what) {
        if (n < 0) throw InvalidArgument("TaskDataset::" + std::string(what) + ": batch size must be >= 0, got " +
                                         std::to_string(n));
    }
    void check_count(Index n, const char* what) const {
        if (n < 0 || n > size())
            throw InvalidArgument("TaskDataset::" + std::string(what) + ": asked for " + std::to_string(n) +
                                  " demos, the dataset has " + std::to_string(size()));
    }

    // Global transition index -> (demo, step).
    std::pair<const Trajectory<S>*, Index> locate(Index g) const {
        const auto it = std::upper_bound(offsets_.begin(), offsets_.end(), g);
        const auto i = static_cast<std::size_t>(it - offsets_.begin() - 1);
        return {&demos_[i], g - offsets_[i]};
    }

    std::vector<Trajectory<S>> demos_;
    std::vector<Index> offsets_;  // transitions before demo i
    Index transitions_ = 0;
    Index task_id_ = -1;
};

/// Demos of several tasks (the paper's D_multi, or a whole demo file): a map
/// from task id to a non-empty TaskDataset, all with the same dims. Task ids
/// iterate in increasing order.
template <class S = float>
class MultiTaskDataset {
public:
    using Scalar = S;

    MultiTaskDataset() = default;

    /// Adds a demo to the dataset of its task (created on first use).
    /// Throws ShapeError naming the task, demo and both sizes on a dims
    /// mismatch with the other tasks.
    void add(Trajectory<S> demo) {
        check_dims(demo.obs_dim(), demo.act_dim(), demo.task_id(), "demo " + std::to_string(num_demos_in(demo.task_id())));
        const Index task = demo.task_id();
        auto it = tasks_.find(task);
        if (it == tasks_.end()) it = tasks_.emplace(task, TaskDataset<S>(task)).first;
        it->second.add(std::move(demo));
    }

    /// Adds every demo of a task dataset (appending if the task exists).
    /// An empty dataset is rejected with InvalidArgument.
    void add(const TaskDataset<S>& task) {
        if (task.empty())
            throw InvalidArgument("MultiTaskDataset::add: the task dataset" +
                                  (task.task_id() >= 0 ? " of task " + std::to_string(task.task_id()) : std::string()) +
                                  " is empty");
        for (const auto& d : task.demos()) add(d);
    }

    /// Every demo of another multi-task dataset.
    void merge(const MultiTaskDataset& other) {
        for (const auto& [id, t] : other.tasks_) add(t);
    }

    bool empty() const { return tasks_.empty(); }
    Index num_tasks() const { return static_cast<Index>(tasks_.size()); }
    bool contains(Index task) const { return tasks_.count(task) > 0; }
    std::vector<Index> task_ids() const {
        std::vector<Index> ids;
        for (const auto& [id, t] : tasks_) ids.push_back(id);
        return ids;
    }
    Index obs_dim() const { return tasks_.empty() ? 0 : tasks_.begin()->second.obs_dim(); }
    Index act_dim() const { return tasks_.empty() ? 0 : tasks_.begin()->second.act_dim(); }
    Index num_demos() const {
        Index n = 0;
        for (const auto& [id, t] : tasks_) n += t.size();
        return n;
    }
    Index num_transitions() const {
        Index n = 0;
        for (const auto& [id, t] : tasks_) n += t.num_transitions();
        return n;
    }

    /// The demos of one task; InvalidArgument listing the tasks if absent.
    const TaskDataset<S>& task(Index id) const {
        const auto it = tasks_.find(id);
        if (it == tasks_.end())
            throw InvalidArgument("MultiTaskDataset: no demos of task " + std::to_string(id) + " (tasks present: " +
                                  task_list() + ")");
        return it->second;
    }
    const TaskDataset<S>& operator[](Index id) const { return task(id); }

    /// A copy holding only the given tasks (each must be present).
    MultiTaskDataset select(const std::vector<Index>& ids) const {
        MultiTaskDataset out;
        for (Index id : ids) out.add(task(id));
        return out;
    }
    /// A copy without one task (e.g. D_multi = all tasks but the target).
    MultiTaskDataset without(Index id) const {
        task(id);
        MultiTaskDataset out;
        for (const auto& [k, t] : tasks_)
            if (k != id) out.add(t);
        return out;
    }

    // ---- sampling (StateError when there is nothing to sample) ----

    /// A task id drawn uniformly among the tasks present.
    Index sample_task(Rng& rng) const {
        if (tasks_.empty()) throw StateError("MultiTaskDataset::sample_task: the dataset has no tasks");
        auto it = tasks_.begin();
        std::advance(it, rng.index(num_tasks()));
        return it->first;
    }
    const Trajectory<S>& sample_demo(Index task_id, Rng& rng) const { return task(task_id).sample_demo(rng); }
    PairBatch<S> sample_pairs(Index task_id, Index n, Rng& rng) const { return task(task_id).sample_pairs(n, rng); }
    TransitionBatch<S> sample_transitions(Index task_id, Index n, Rng& rng) const {
        return task(task_id).sample_transitions(n, rng);
    }

private:
    Index num_demos_in(Index task) const {
        const auto it = tasks_.find(task);
        return it == tasks_.end() ? 0 : it->second.size();
    }

    void check_dims(Index obs, Index act, Index task, const std::string& demo) const {
        if (tasks_.empty()) return;
        const std::string where = "MultiTaskDataset: task " + std::to_string(task) + " " + demo;
        if (obs != obs_dim())
            throw ShapeError(where + " has obs_dim " + std::to_string(obs) + ", but the dataset has " +
                             std::to_string(obs_dim()));
        if (act != act_dim())
            throw ShapeError(where + " has act_dim " + std::to_string(act) + ", but the dataset has " +
                             std::to_string(act_dim()));
    }

    std::string task_list() const {
        if (tasks_.empty()) return "none";
        std::string s;
        for (const auto& [id, t] : tasks_) s += (s.empty() ? "" : ", ") + std::to_string(id);
        return s;
    }

    std::map<Index, TaskDataset<S>> tasks_;
};

/// All (s, a) pairs of the given tasks of a dataset, concatenated.
template <class S>
std::pair<Matrix<S>, Matrix<S>> stack_pairs_of(const MultiTaskDataset<S>& data, const std::vector<Index>& tasks) {
    Index n = 0;
    for (Index t : tasks) n += data.task(t).num_transitions();
    Matrix<S> obs(data.obs_dim(), n), act(data.act_dim(), n);
    Index c = 0;
    for (Index t : tasks)
        for (const auto& d : data.task(t).demos()) {
            obs.middleCols(c, d.length()) = d.observations().leftCols(d.length());
            act.middleCols(c, d.length()) = d.actions();
            c += d.length();
        }
    return {std::move(obs), std::move(act)};
}

/// The other tasks of a dataset (D_multi's task ids).
template <class S>
std::vector<Index> pool_tasks(const MultiTaskDataset<S>& demos, Index target_task) {
    std::vector<Index> out;
    for (Index t : demos.task_ids())
        if (t != target_task) out.push_back(t);
    return out;
}

/// `n` pairs of the listed tasks into `obs` and `act` (resized to n
/// columns), each pair from a task drawn uniformly among them (so every task
/// weighs the same, however many demos it has). StateError for no tasks.
template <class S>
void sample_pairs_over(const MultiTaskDataset<S>& data, const std::vector<Index>& tasks, Index n, Rng& rng,
                       Matrix<S>& obs, Matrix<S>& act) {
    if (tasks.empty()) throw StateError("sample_pairs_over: no tasks to sample from");
    obs.resize(data.obs_dim(), n);
    act.resize(data.act_dim(), n);
    for (Index k = 0; k < n; ++k) {
        const Index t = tasks[static_cast<std::size_t>(rng.index(static_cast<Index>(tasks.size())))];
        const auto p = data.task(t).sample_pairs(1, rng);
        obs.col(k) = p.obs.col(0);
        act.col(k) = p.act.col(0);
    }
}

/// Checks the demonstrations an IRL method is given: the target task present
/// and non-empty, every task non-empty, dimensions obs_dim and act_dim;
/// the errors name `who`.
template <class S>
void check_demos(const data::MultiTaskDataset<S>& demos, Index target_task, Index obs_dim, Index act_dim,
                 std::string_view who) {
    const std::string w(who);
    if (!demos.contains(target_task) || demos.task(target_task).empty())
        throw InvalidArgument(w + ": no demonstrations of the target task " + std::to_string(target_task));
    if (demos.obs_dim() != obs_dim || demos.act_dim() != act_dim)
        throw ShapeError(w + ": demonstrations have obs_dim " + std::to_string(demos.obs_dim()) + ", act_dim " +
                         std::to_string(demos.act_dim()) + "; the environment has " + std::to_string(obs_dim) + ", " +
                         std::to_string(act_dim));
    for (Index t : demos.task_ids())
        if (demos.task(t).empty()) throw InvalidArgument(w + ": task " + std::to_string(t) + " has an empty dataset");
}

}  // namespace mpirl::data
