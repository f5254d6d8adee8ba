// thread_scaling_probe: how much a second thread adds on this machine, for work that
// needs no memory (floating-point chains in registers) and for work that streams memory
// (a triad over arrays far larger than the cache). A DEM step sits between the two.
//
// The register-bound work is measured twice. With few independent chains it is bound by
// the latency of each operation: it leaves most of the core's floating-point units idle,
// so it gains ~2x from a second thread even when the machine's two "cores" are two
// hardware threads of one physical core (a virtual machine need not say so). With many
// chains it keeps the units busy: on two real cores it still gains ~2x, on two hardware
// threads of one core it gains next to nothing, as both threads share the same units.
// Code that keeps the units busy (a vectorised contact law) gains less from a hardware
// thread than code that waits (on latency, branches, memory), such as most of LIGGGHTS.
//
// Usage: thread_scaling_probe [seconds per measurement = 2]
// Each figure is the best of 3 runs of about that length; the speed-up is the work done
// per second by 2 threads over that of 1.
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <vector>

namespace {

double now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

// kChains independent multiply-add chains per thread, without memory traffic: 8 are
// bound by the operations' latency, 48 by the floating-point units' throughput; returns
// the chain operations per second over all threads.
template <int kChains>
double register_rate(int threads, double seconds) {
  double best = 0;
  for (int rep = 0; rep < 3; ++rep) {
    long long total = 0;
    const double t0 = now();
#pragma omp parallel num_threads(threads) reduction(+ : total)
    {
      double a[kChains];
      for (int k = 0; k < kChains; ++k) a[k] = 1.0 + 1e-9 * (k + omp_get_thread_num());
      long long ops = 0;
      while (now() - t0 < seconds) {
        for (int it = 0; it < 100000; ++it)
          for (int k = 0; k < kChains; ++k) a[k] = a[k] * 0.9999999 + 1e-7;
        ops += 100000LL * kChains;
      }
      double sum = 0;
      for (double v : a) sum += v;
      if (sum == 12345.0) std::printf("%g\n", sum);  // keeps the chains alive
      total += ops;
    }
    best = std::max(best, double(total) / (now() - t0));
  }
  return best;
}

// a = b + s c over arrays of 3 x 32 MiB per thread (allocated and touched before the
// clock starts); returns bytes moved per second over all threads.
double memory_rate(int threads, double seconds) {
  const std::size_t n = (32u << 20) / sizeof(double);
  double best = 0;
  for (int rep = 0; rep < 3; ++rep) {
    double bytes = 0, t0 = 0, t1 = 0;
#pragma omp parallel num_threads(threads) reduction(+ : bytes)
    {
      std::vector<double> a(n, 0.0), b(n, 1.0), c(n, 2.0);
#pragma omp barrier
#pragma omp single
      t0 = now();
      double moved = 0;
      while (now() - t0 < seconds) {
        for (std::size_t i = 0; i < n; ++i) a[i] = b[i] + 0.5 * c[i];
        moved += 3.0 * double(n) * sizeof(double);
      }
#pragma omp barrier
#pragma omp single
      t1 = now();
      if (a[n / 2] == -1.0) std::printf("%g\n", a[0]);  // keeps the stores alive
      bytes += moved;
    }
    best = std::max(best, bytes / (t1 - t0));
  }
  return best;
}

}  // namespace

int main(int argc, char** argv) {
  const double seconds = argc > 1 ? std::atof(argv[1]) : 2.0;
  if (!(seconds > 0)) {
    std::fprintf(stderr, "usage: thread_scaling_probe [seconds per measurement > 0]\n");
    return 2;
  }
  const double r1 = register_rate<8>(1, seconds), r2 = register_rate<8>(2, seconds);
  const double u1 = register_rate<48>(1, seconds), u2 = register_rate<48>(2, seconds);
  const double m1 = memory_rate(1, seconds), m2 = memory_rate(2, seconds);
  std::printf("register-bound, latency (8 chains):     1 thread %.3e op/s, 2 threads %.3e op/s, speed-up %.2f\n", r1, r2,
              r2 / r1);
  std::printf("register-bound, throughput (48 chains): 1 thread %.3e op/s, 2 threads %.3e op/s, speed-up %.2f\n", u1,
              u2, u2 / u1);
  std::printf("memory-bound:                           1 thread %.3e B/s, 2 threads %.3e B/s, speed-up %.2f\n", m1, m2,
              m2 / m1);
  std::printf("register_speedup=%.2f throughput_speedup=%.2f memory_speedup=%.2f\n", r2 / r1, u2 / u1, m2 / m1);
  return 0;
}
