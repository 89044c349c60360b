// The acting path allocates nothing: after a first call, Mlp::forward at
// batch 1 and DiagGaussian::sample make no heap allocation; neither does a
// whole training step (forward, loss, backward, Adam) at a batch size seen
// before. Counted by
// replacing the global operator new and, on glibc, by interposing malloc
// (Eigen allocates with malloc, not new). Interposition is left out under
// sanitizers, which provide their own allocator.
#include <catch2/catch.hpp>

#include <mpirl/nn/adam.hpp>
#include <mpirl/nn/gaussian.hpp>
#include <mpirl/nn/loss.hpp>
#include <mpirl/nn/mlp.hpp>

#include <atomic>
#include <cstdlib>
#include <new>

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define MPIRL_TEST_SANITIZED 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer) || __has_feature(memory_sanitizer)
#define MPIRL_TEST_SANITIZED 1
#endif
#endif

namespace {

std::atomic<bool> g_counting{false};
std::atomic<long> g_allocations{0};

void note_allocation() {
    if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
}

/// Counts heap allocations made while it is alive.
struct AllocationCounter {
    AllocationCounter() {
        g_allocations = 0;
        g_counting = true;
    }
    ~AllocationCounter() { g_counting = false; }
    long count() const { return g_allocations.load(); }
};

}  // namespace

#ifndef MPIRL_TEST_SANITIZED
#define MPIRL_TEST_COUNTS_ALLOCATIONS 1

#if defined(__GNUC__) && !defined(__clang__)
// The replacements pair malloc with free on purpose.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif

void* operator new(std::size_t n) {
    note_allocation();
    if (void* p = std::malloc(n ? n : 1)) return p;
    throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
    note_allocation();
    return std::malloc(n ? n : 1);
}
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept { return operator new(n, std::nothrow); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

#if defined(__GLIBC__)
// glibc's own entry points, so the interposers below can forward to them.
extern "C" void* __libc_malloc(std::size_t);
extern "C" void* __libc_calloc(std::size_t, std::size_t);
extern "C" void* __libc_realloc(void*, std::size_t);
extern "C" void* __libc_memalign(std::size_t, std::size_t);

extern "C" void* malloc(std::size_t n) {
    note_allocation();
    return __libc_malloc(n);
}
extern "C" void* calloc(std::size_t n, std::size_t s) {
    note_allocation();
    return __libc_calloc(n, s);
}
extern "C" void* realloc(void* p, std::size_t n) {
    note_allocation();
    return __libc_realloc(p, n);
}
extern "C" void* aligned_alloc(std::size_t a, std::size_t n) {
    note_allocation();
    return __libc_memalign(a, n);
}
extern "C" int posix_memalign(void** out, std::size_t a, std::size_t n) {
    note_allocation();
    void* p = __libc_memalign(a, n);
    if (!p) return 12;  // ENOMEM
    *out = p;
    return 0;
}
#endif
#endif

using namespace mpirl;

TEST_CASE("No heap allocation: the counter itself sees allocations", "[nn][alloc]") {
#ifdef MPIRL_TEST_COUNTS_ALLOCATIONS
    long seen = 0;
    {
        AllocationCounter c;
        MatrixF m(64, 64);  // Eigen allocates through malloc
        m.setZero();
        std::vector<int>* v = new std::vector<int>(10);
        delete v;
        seen = c.count();
    }
    REQUIRE(seen >= 2);
#else
    WARN("allocation counting is disabled under sanitizers");
#endif
}

TEST_CASE("No heap allocation: Mlp::forward at batch 1 and DiagGaussian::sample", "[nn][alloc]") {
#ifdef MPIRL_TEST_COUNTS_ALLOCATIONS
    Rng rng(1);
    nn::Mlp<float> net(30, {256, 256}, 4, nn::Activation::Relu, nn::Activation::Identity, rng);
    nn::DiagGaussian<float> head(4, -0.5);
    MatrixF obs(30, 1), action;
    rng.fill_normal(obs);
    head.sample(net.forward(obs), rng, action);  // first call sizes the buffers
    long forward_allocs = 0;
    float checksum = 0.0f;
    {
        AllocationCounter c;
        for (int step = 0; step < 100; ++step) {
            obs(0, 0) = static_cast<float>(step) * 0.01f;
            const MatrixF& mean = net.forward(obs);
            head.sample(mean, rng, action);
            checksum += action(0, 0);
        }
        forward_allocs = c.count();
    }
    REQUIRE(std::isfinite(checksum));
    REQUIRE(forward_allocs == 0);

    // Same for a tanh network with a map as input (no temporary copy).
    nn::Mlp<float> tnet(30, {64}, 2, nn::Activation::Tanh, nn::Activation::Tanh, rng);
    tnet.forward(obs);
    long map_allocs = 0;
    {
        AllocationCounter c;
        for (int step = 0; step < 10; ++step) tnet.forward(Eigen::Map<const MatrixF>(obs.data(), 30, 1));
        map_allocs = c.count();
    }
    REQUIRE(map_allocs == 0);
#else
    WARN("allocation counting is disabled under sanitizers");
#endif
}

TEST_CASE("No heap allocation: a training step at a batch size seen before", "[nn][alloc]") {
#ifdef MPIRL_TEST_COUNTS_ALLOCATIONS
    Rng rng(2);
    nn::Mlp<float> net(30, {256, 256}, 4, nn::Activation::Tanh, nn::Activation::Identity, rng);
    nn::Adam<float> opt;
    for (Index batch : {Index(128), Index(2048)}) {
        INFO("batch " << batch);
        MatrixF x(30, batch), y(4, batch), grad;
        rng.fill_normal(x);
        rng.fill_normal(y);
        auto step = [&] {
            net.zero_grad();
            const float loss = nn::mse(net.forward(x), y, grad);
            net.accumulate_gradients(grad);
            opt.step(net.parameters(), net.gradients());
            return loss;
        };
        step();  // sizes the caches, the gradient and Adam's moments
        long allocs = 0;
        float loss = 0.0f;
        {
            AllocationCounter c;
            for (int i = 0; i < 3; ++i) loss = step();
            allocs = c.count();
        }
        REQUIRE(std::isfinite(loss));
        REQUIRE(allocs == 0);
    }
#else
    WARN("allocation counting is disabled under sanitizers");
#endif
}
