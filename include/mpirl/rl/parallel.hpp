// mpirl/rl/parallel.hpp
// A second lane of execution: one persistent helper thread that runs one
// task while the caller runs another. Work is split by what it is (policy
// net vs value net, one half of the environments vs the other), never by
// thread count, so results are identical with one thread or two.
#pragma once

#include <condition_variable>
#include <exception>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <utility>

#include "mpirl/core/error.hpp"

namespace mpirl::rl {

namespace detail {

/// One helper thread, fed one task at a time. The task is referenced, not
/// copied: run_pair keeps it alive until the helper has finished.
class HelperThread {
public:
    HelperThread() : thread_([this] { loop(); }) {}
    HelperThread(const HelperThread&) = delete;
    HelperThread& operator=(const HelperThread&) = delete;
    ~HelperThread() {
        {
            std::lock_guard<std::mutex> lock(mutex_);
            stop_ = true;
        }
        cv_.notify_all();
        thread_.join();
    }

    template <class F>
    void submit(F& f) {
        {
            std::lock_guard<std::mutex> lock(mutex_);
            object_ = const_cast<void*>(static_cast<const void*>(std::addressof(f)));
            call_ = [](void* o) { (*static_cast<F*>(o))(); };
            error_ = nullptr;
            pending_ = true;
        }
        cv_.notify_all();
    }

    /// Waits for the submitted task and rethrows what it threw.
    void wait() {
        std::unique_lock<std::mutex> lock(mutex_);
        done_cv_.wait(lock, [this] { return !pending_; });
        if (error_) std::rethrow_exception(std::exchange(error_, nullptr));
    }

private:
    void loop() {
        std::unique_lock<std::mutex> lock(mutex_);
        for (;;) {
            cv_.wait(lock, [this] { return stop_ || (pending_ && object_ != nullptr); });
            if (stop_) return;
            void* o = std::exchange(object_, nullptr);
            lock.unlock();
            std::exception_ptr err;
            try {
                call_(o);
            } catch (...) {
                err = std::current_exception();
            }
            lock.lock();
            error_ = err;
            pending_ = false;
            done_cv_.notify_all();
        }
    }

    std::mutex mutex_;
    std::condition_variable cv_, done_cv_;
    void* object_ = nullptr;
    void (*call_)(void*) = nullptr;
    std::exception_ptr error_;
    bool pending_ = false;
    bool stop_ = false;
    std::thread thread_;
};

}  // namespace detail

/// Owns an optional helper thread. Copying gives the copy its own helper
/// (threads are not shared), moving transfers it.
class Lanes {
public:
    Lanes() = default;
    explicit Lanes(int threads) { set_threads(threads); }
    Lanes(const Lanes& o) : Lanes(o.threads()) {}
    Lanes& operator=(const Lanes& o) {
        if (this != &o) set_threads(o.threads());
        return *this;
    }
    Lanes(Lanes&&) noexcept = default;
    Lanes& operator=(Lanes&&) noexcept = default;

    /// 1 (everything on the calling thread) or 2 (one helper thread).
    void set_threads(int threads) {
        if (threads != 1 && threads != 2)
            throw InvalidArgument("threads must be 1 or 2, got " + std::to_string(threads));
        if (threads == 2 && !helper_) helper_ = std::make_unique<detail::HelperThread>();
        if (threads == 1) helper_.reset();
    }
    int threads() const { return helper_ ? 2 : 1; }

    /// Runs a() on this thread and b() on the helper (or both here, a first).
    /// Both finish before it returns; an exception from either is rethrown
    /// (a's first).
    template <class A, class B>
    void run_pair(A&& a, B&& b) {
        if (!helper_) {
            a();
            b();
            return;
        }
        helper_->submit(b);
        std::exception_ptr err;
        try {
            a();
        } catch (...) {
            err = std::current_exception();
        }
        try {
            helper_->wait();
        } catch (...) {
            if (!err) err = std::current_exception();
        }
        if (err) std::rethrow_exception(err);
    }

private:
    std::unique_ptr<detail::HelperThread> helper_;
};

}  // namespace mpirl::rl
