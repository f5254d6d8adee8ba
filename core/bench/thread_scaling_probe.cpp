// thread_scaling_probe: how much a second thread adds on this machine, for work that
// needs no memory (dependent floating-point chains in registers) and for work that
// streams memory (a triad over arrays far larger than the cache). A DEM step sits
// between the two. When the machine's two "cores" are two hardware threads of one
// physical core (a virtual machine may not say so), register-bound work gains little
// from the second thread and memory-bound work more; on two real cores both gain ~2x.
// That bounds what any code, ours or LIGGGHTS, can gain from its second thread here.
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

// Eight independent multiply-add chains per thread (enough to keep the FP units busy
// without memory traffic); returns the chain operations per second over all threads.
double register_rate(int threads, double seconds) {
  double best = 0;
  for (int rep = 0; rep < 3; ++rep) {
    long long total = 0;
    const double t0 = now();
#pragma omp parallel num_threads(threads) reduction(+ : total)
    {
      double a[8];
      for (int k = 0; k < 8; ++k) a[k] = 1.0 + 1e-9 * (k + omp_get_thread_num());
      long long ops = 0;
      while (now() - t0 < seconds) {
        for (int it = 0; it < 100000; ++it)
          for (int k = 0; k < 8; ++k) a[k] = a[k] * 0.9999999 + 1e-7;
        ops += 800000;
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
  const double r1 = register_rate(1, seconds), r2 = register_rate(2, seconds);
  const double m1 = memory_rate(1, seconds), m2 = memory_rate(2, seconds);
  std::printf("register-bound: 1 thread %.3e op/s, 2 threads %.3e op/s, speed-up %.2f\n", r1, r2, r2 / r1);
  std::printf("memory-bound:   1 thread %.3e B/s, 2 threads %.3e B/s, speed-up %.2f\n", m1, m2, m2 / m1);
  std::printf("register_speedup=%.2f memory_speedup=%.2f\n", r2 / r1, m2 / m1);
  return 0;
}
