// An LD_PRELOAD shim for the runner's tests: pthread_create fails with
// EAGAIN (as at the system's thread limit) once MPIRL_THREAD_LIMIT threads
// have been created, so the runner's handling of a thread it cannot create
// is tested on any machine (root ignores ulimit -u).
#include <dlfcn.h>
#include <pthread.h>

#include <atomic>
#include <cerrno>
#include <cstdlib>

namespace {
std::atomic<int> created{0};

// Only this process is limited: programs it starts (gnuplot) do not load the shim.
[[gnu::constructor]] void keep_to_this_process() { unsetenv("LD_PRELOAD"); }
}  // namespace

extern "C" int pthread_create(pthread_t* thread, const pthread_attr_t* attr, void* (*start)(void*), void* arg) {
    using Fn = int (*)(pthread_t*, const pthread_attr_t*, void* (*)(void*), void*);
    static const Fn real = reinterpret_cast<Fn>(dlsym(RTLD_NEXT, "pthread_create"));
    const char* limit = std::getenv("MPIRL_THREAD_LIMIT");
    if (limit != nullptr && created.fetch_add(1) >= std::atoi(limit)) return EAGAIN;
    return real(thread, attr, start, arg);
}
