// The AVX2 pair kernel (see pair_batch.hpp). Compiled for AVX2 through the function's
// target attribute, so the rest of the build stays baseline x86-64 and the kernel is
// chosen at run time. AVX2 without FMA: a fused multiply-add rounds once where the scalar
// law rounds twice, and the results must match the scalar law bit for bit.
#include "dem/contact/pair_batch.hpp"

#include "dem/contact/law.hpp"

#include <cstdlib>

#if defined(__x86_64__)
#include <immintrin.h>
#endif

#include <cstring>
#include <new>

namespace dem::contact {

void PairBatch::reserve(std::size_t n) {
  const std::size_t cap = (n + kGroup - 1) / kGroup * kGroup;
  if (cap <= cap_) return;
  constexpr std::size_t kPage = 4096;
  const std::size_t field_bytes = cap * kFieldCount * sizeof(double);
  const std::size_t bytes = (field_bytes + 2 * cap * sizeof(std::uint32_t) + kPage - 1) / kPage * kPage;
  void* block = std::aligned_alloc(kPage, bytes);
  if (!block) throw std::bad_alloc();
  std::memset(block, 0, bytes);  // zeros, and the first touch of its pages by this thread
  block_.reset(block);
  cap_ = cap;
  data_ = static_cast<double*>(block);
  entry_ = reinterpret_cast<std::uint32_t*>(static_cast<char*>(block) + field_bytes);
  row_end_ = entry_ + cap;
}

#if defined(__x86_64__)

bool pair_batch_available() {
  static const bool ok = __builtin_cpu_supports("avx2");
  return ok;
}

namespace {

using V = __m256d;
#define DEM_AVX2 [[gnu::target("avx2"), gnu::always_inline]] inline

DEM_AVX2 V add(V a, V b) { return _mm256_add_pd(a, b); }
DEM_AVX2 V sub(V a, V b) { return _mm256_sub_pd(a, b); }
DEM_AVX2 V mul(V a, V b) { return _mm256_mul_pd(a, b); }
DEM_AVX2 V div(V a, V b) { return _mm256_div_pd(a, b); }
DEM_AVX2 V neg(V a) { return _mm256_xor_pd(a, _mm256_set1_pd(-0.0)); }
// Where `mask`, b; else a (the scalar law's `mask ? b : a`).
DEM_AVX2 V pick(V mask, V a, V b) { return _mm256_blendv_pd(a, b, mask); }
// Ordered comparisons: false when either side is NaN, as in C++.
DEM_AVX2 V greater(V a, V b) { return _mm256_cmp_pd(a, b, _CMP_GT_OQ); }
DEM_AVX2 V less(V a, V b) { return _mm256_cmp_pd(a, b, _CMP_LT_OQ); }
// (a·b) as Eigen sums a 3-vector: (a_x b_x + a_y b_y) + a_z b_z.
// Field f of the four contacts of group g.
DEM_AVX2 V in(const double* g, PairBatch::Field f) { return _mm256_loadu_pd(g + f * PairBatch::kGroup); }
DEM_AVX2 void out(double* g, PairBatch::Field f, V value) { _mm256_storeu_pd(g + f * PairBatch::kGroup, value); }
DEM_AVX2 V dot3(V ax, V ay, V az, V bx, V by, V bz) { return add(add(mul(ax, bx), mul(ay, by)), mul(az, bz)); }

}  // namespace

[[gnu::target("avx2")]] void evaluate_pair_batch(const UniformPairLaw& law, PairBatch& b, std::size_t n) {
  const V zero = _mm256_setzero_pd();
  const V one = _mm256_set1_pd(1.0);
  const V half = _mm256_set1_pd(0.5);
  const V rsum = _mm256_set1_pd(law.rsum);
  const V radius = _mm256_set1_pd(law.radius);
  const V k_n = _mm256_set1_pd(law.stiffness);
  const V gamma_n = _mm256_set1_pd(law.gamma_n);
  const V k_t = _mm256_set1_pd(law.k_t);
  const V minus_k_t = _mm256_set1_pd(-law.k_t);
  const V gamma_t = _mm256_set1_pd(law.gamma_t);
  const V friction = _mm256_set1_pd(law.friction);
  const V adhesion = _mm256_set1_pd(law.adhesion);
  const V dt = _mm256_set1_pd(law.dt);
  const V half_dt = _mm256_set1_pd(0.5 * law.dt);
  const V sign_bit = _mm256_set1_pd(-0.0);
  const V tilt2 = _mm256_set1_pd(kRescaleTilt2);
  for (std::size_t c = 0; c < n; c += 4) {
    double* const g = b.group(c / 4);
    // Geometry: normal (partner → i), overlap, lever arm to the contact point.
    const V dist = _mm256_sqrt_pd(in(g, PairBatch::kR2));
    const V inv = div(one, dist);
    const V nx = mul(in(g, PairBatch::kDx), inv);
    const V ny = mul(in(g, PairBatch::kDy), inv);
    const V nz = mul(in(g, PairBatch::kDz), inv);
    const V overlap = sub(rsum, dist);
    const V arm = sub(radius, mul(half, overlap));
    // v_rel = (v_i − v_j) − (R (ω_i + ω_j)) × n
    const V ax = mul(arm, in(g, PairBatch::kWx));
    const V ay = mul(arm, in(g, PairBatch::kWy));
    const V az = mul(arm, in(g, PairBatch::kWz));
    const V vrx = sub(in(g, PairBatch::kVx), sub(mul(ay, nz), mul(az, ny)));
    const V vry = sub(in(g, PairBatch::kVy), sub(mul(az, nx), mul(ax, nz)));
    const V vrz = sub(in(g, PairBatch::kVz), sub(mul(ax, ny), mul(ay, nx)));
    const V v_n = dot3(vrx, vry, vrz, nx, ny, nz);
    const V vtx = sub(vrx, mul(v_n, nx));
    const V vty = sub(vry, mul(v_n, ny));
    const V vtz = sub(vrz, mul(v_n, nz));
    // touching() and normal_force(): the law, or its average over the step at either end
    // of the contact (both computed, one picked).
    const V half_travel = mul(half_dt, _mm256_andnot_pd(sign_bit, v_n));  // |v_n| dt/2
    const V top = add(overlap, half_travel);
    const V valid = greater(top, zero);
    const V bottom = sub(overlap, half_travel);
    const V inside = greater(bottom, zero);
    const V span = add(half_travel, half_travel);
    const V law_fn = sub(mul(k_n, overlap), mul(gamma_n, v_n));
    const V coverage = pick(inside, div(top, span), one);
    V fn = pick(inside, mul(coverage, sub(mul(k_n, mul(half, top)), mul(gamma_n, v_n))), law_fn);
    if (law.clamped) {
      const V kh = mul(k_n, half_travel);
      const V force_top = add(law_fn, kh);
      const V leaving = pick(greater(sub(law_fn, kh), zero),
                             pick(greater(force_top, zero), zero, mul(mul(half, force_top), div(force_top, add(kh, kh)))),
                             law_fn);
      fn = pick(greater(v_n, zero), fn, leaving);
    }
    fn = pick(valid, zero, fn);
    // tangential_force(): rotate_into_plane(), then the spring and the Coulomb cap.
    V sx = in(g, PairBatch::kSx), sy = in(g, PairBatch::kSy), sz = in(g, PairBatch::kSz);
    const V hn = dot3(sx, sy, sz, nx, ny, nz);
    const V len2 = dot3(sx, sy, sz, sx, sy, sz);
    sx = sub(sx, mul(hn, nx));
    sy = sub(sy, mul(hn, ny));
    sz = sub(sz, mul(hn, nz));
    const V hn2 = mul(hn, hn);
    const V new2 = sub(len2, hn2);
    const V rescale = _mm256_and_pd(greater(hn2, mul(tilt2, len2)), greater(new2, zero));
    const V scale = _mm256_sqrt_pd(div(len2, new2));
    sx = pick(rescale, sx, mul(sx, scale));
    sy = pick(rescale, sy, mul(sy, scale));
    sz = pick(rescale, sz, mul(sz, scale));
    sx = add(sx, mul(vtx, dt));
    sy = add(sy, mul(vty, dt));
    sz = add(sz, mul(vtz, dt));
    V ftx = sub(mul(minus_k_t, sx), mul(gamma_t, vtx));
    V fty = sub(mul(minus_k_t, sy), mul(gamma_t, vty));
    V ftz = sub(mul(minus_k_t, sz), mul(gamma_t, vtz));
    const V cap = mul(friction, pick(greater(fn, zero), zero, fn));
    const V ft2 = dot3(ftx, fty, ftz, ftx, fty, ftz);
    const V slide = greater(ft2, mul(cap, cap));
    const V shrink = div(cap, _mm256_sqrt_pd(ft2));
    const V cx = mul(ftx, shrink), cy = mul(fty, shrink), cz = mul(ftz, shrink);
    sx = pick(slide, sx, div(neg(cx), k_t));
    sy = pick(slide, sy, div(neg(cy), k_t));
    sz = pick(slide, sz, div(neg(cz), k_t));
    ftx = pick(slide, ftx, cx);
    fty = pick(slide, fty, cy);
    ftz = pick(slide, ftz, cz);
    // Adhesion, the total force and the friction torque.
    const V f_normal = sub(fn, mul(adhesion, coverage));
    out(g, PairBatch::kFx, add(mul(f_normal, nx), ftx));
    out(g, PairBatch::kFy, add(mul(f_normal, ny), fty));
    out(g, PairBatch::kFz, add(mul(f_normal, nz), ftz));
    const V minus_arm = neg(arm);
    out(g, PairBatch::kTx, mul(minus_arm, sub(mul(ny, ftz), mul(nz, fty))));
    out(g, PairBatch::kTy, mul(minus_arm, sub(mul(nz, ftx), mul(nx, ftz))));
    out(g, PairBatch::kTz, mul(minus_arm, sub(mul(nx, fty), mul(ny, ftx))));
    out(g, PairBatch::kSx, sx);
    out(g, PairBatch::kSy, sy);
    out(g, PairBatch::kSz, sz);
    out(g, PairBatch::kValid, _mm256_and_pd(valid, one));
  }
}

#else

bool pair_batch_available() { return false; }

// Never called: System takes the scalar law where pair_batch_available() is false.
void evaluate_pair_batch(const UniformPairLaw&, PairBatch&, std::size_t) { std::abort(); }

#endif

}  // namespace dem::contact
