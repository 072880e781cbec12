// XLA FFI lowering (CPU) of dlgjk_jax.geometry.pair_bounds: the broadphase bounds of
// collider pairs, one (lower, upper) per (state, collider pair).
//
// The JAX function `pair_bounds` (dlgjk_jax/geometry/pair_bounds.py) is the contract;
// this file is its CPU lowering, called through `jax.ffi.ffi_call` with targets
// "dlgjk_pair_bounds_f32" / "dlgjk_pair_bounds_f64" (handler symbols
// DlgjkPairBoundsF32, DlgjkPairBoundsF64).
//
// Operands (B... = batch axes that `jax.vmap` adds with vmap_method="expand_dims";
// each operand's batch axis has either the full size or 1, which broadcasts):
//   rot            (B..., C, 3, 3) T  every collider's link pose: world = rot @ p + trans
//   trans          (B..., C, 3) T     metres
//   center         (B..., C, 3) T     bounding-sphere centre (vertex mean), link frame
//   radius         (B..., C) T        bounding-sphere radius, metres
//   segment        (B..., C, 2, 3) T  bounding-capsule segment ends, link frame
//   capsule_radius (B..., C) T        bounding-capsule radius, metres
//   col_a, col_b   (B..., K) int32    the collider pairs, indices in [0, C)
// Attribute: margin_eps (float64, capsule.MARGIN_EPS, passed so that it is defined once).
// Results: lower (B..., K) T, upper (B..., K) T.
//
// For each batch element, with m = the posed centres and s the posed segments of all C
// colliders, scale = max |m| + max radius, and for the pair (a, b):
//   upper = |m_a - m_b|
//   lower = max(upper - radius_a - radius_b,
//               |seg_a - seg_b| - cap_a - cap_b - margin_eps eps (|s_a| + |s_b| + scale))
// exactly the maths of capsule.lower_bound and colliders.pair_bounds, as written
// (NaN in, NaN out; jnp.maximum and jnp.max propagate NaN). A collider index outside
// [0, C) gives lower = upper = NaN.
//
// Plain float arithmetic in T, no FMA contraction (-ffp-contract=off): results agree
// with the pure-JAX reference to rounding, not bit for bit; the rounding margin of the
// capsule bound covers either rounding.
//
// Threads: the batch elements are shared, in chunks of kChunk from an atomic counter,
// by dlgjk::thread_count threads (the calling thread and the rest started per call).
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <limits>
#include <system_error>
#include <thread>
#include <vector>

#include "ffi_batch.h"
#include "gjk_math.h"
#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;

namespace {

constexpr int64_t kChunk = 8;  // batch elements (states) per unit of work

template <typename T>
T clip01(T x) {  // jnp.clip(x, 0, 1): NaN stays NaN
  return x < T(0) ? T(0) : (x > T(1) ? T(1) : x);
}

template <typename T>
T norm3(const T* v) {
  return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
}

// pose_points for one point: sum over k of p[k] * rot[i, k], then + trans[i].
template <typename T>
void pose_point(const T* rot, const T* trans, const T* p, T* out) {
  for (int i = 0; i < 3; ++i) {
    out[i] = p[0] * rot[3 * i] + p[1] * rot[3 * i + 1] + p[2] * rot[3 * i + 2] + trans[i];
  }
}

// capsule.segment_distance: the distance of the segments [p0, p1] and [q0, q1].
template <typename T>
T segment_distance(const T* p0, const T* p1, const T* q0, const T* q1) {
  T d1[3], d2[3], r[3];
  for (int i = 0; i < 3; ++i) {
    d1[i] = p1[i] - p0[i];
    d2[i] = q1[i] - q0[i];
    r[i] = p0[i] - q0[i];
  }
  using dlgjk::internal::dot;
  const T a = dot(d1, d1), e = dot(d2, d2), f = dot(d2, r);
  const T c = dot(d1, r), b = dot(d1, d2);
  const T tiny = std::numeric_limits<T>::min();
  const T safe_a = dlgjk::internal::nan_max(a, tiny), safe_e = dlgjk::internal::nan_max(e, tiny);
  const T denom = a * e - b * b;
  T s = denom > T(0) ? clip01((b * f - c * e) / dlgjk::internal::nan_max(denom, tiny)) : T(0);
  T t = (b * s + f) / safe_e;
  s = t < T(0) ? clip01(-c / safe_a) : (t > T(1) ? clip01((b - c) / safe_a) : s);
  t = clip01(t);
  s = a > T(0) ? (e > T(0) ? s : clip01(-c / safe_a)) : T(0);
  t = e > T(0) ? (a > T(0) ? t : clip01(f / safe_e)) : T(0);
  T v[3];
  for (int i = 0; i < 3; ++i) v[i] = (p0[i] + s * d1[i]) - (q0[i] + t * d2[i]);
  return norm3(v);
}

template <ffi::DataType DT>
ffi::Error pair_bounds(ffi::Buffer<DT> rot, ffi::Buffer<DT> trans, ffi::Buffer<DT> center,
                       ffi::Buffer<DT> radius, ffi::Buffer<DT> segment,
                       ffi::Buffer<DT> capsule_radius, ffi::Buffer<ffi::S32> col_a,
                       ffi::Buffer<ffi::S32> col_b, double margin_eps,
                       ffi::ResultBuffer<DT> lower, ffi::ResultBuffer<DT> upper) {
  using T = ffi::NativeType<DT>;
  const char* who = "pair_bounds";
  auto out_dims = lower->dimensions();
  if (out_dims.size() < 1) return ffi::Error::InvalidArgument("pair_bounds: lower rank < 1");
  const std::vector<int64_t> batch(out_dims.begin(), out_dims.end() - 1);
  const int64_t k = out_dims[out_dims.size() - 1];
  dlgjk::Batched rot_op, trans_op, center_op, radius_op, seg_op, cap_op, ca_op, cb_op, unused;
  std::vector<int64_t> rot_dims;
  ffi::Error err = dlgjk::batch_strides(who, "rot", rot.dimensions(), batch, {-1, 3, 3},
                                        &rot_op, &rot_dims);
  if (err.failure()) return err;
  const int64_t n_col = rot_dims[0];
  const struct {
    const char* name;
    ffi::AnyBuffer::Dimensions dims;
    std::vector<int64_t> base;
    dlgjk::Batched* op;
  } operands[] = {
      {"trans", trans.dimensions(), {n_col, 3}, &trans_op},
      {"center", center.dimensions(), {n_col, 3}, &center_op},
      {"radius", radius.dimensions(), {n_col}, &radius_op},
      {"segment", segment.dimensions(), {n_col, 2, 3}, &seg_op},
      {"capsule_radius", capsule_radius.dimensions(), {n_col}, &cap_op},
      {"col_a", col_a.dimensions(), {k}, &ca_op},
      {"col_b", col_b.dimensions(), {k}, &cb_op},
      {"upper", upper->dimensions(), {k}, &unused},
  };
  for (const auto& o : operands) {
    err = dlgjk::batch_strides(who, o.name, o.dims, batch, o.base, o.op);
    if (err.failure()) return err;
  }
  int64_t n_batch = 1;
  for (int64_t d : batch) n_batch *= d;
  if (n_batch * k == 0) return ffi::Error::Success();

  const T margin_unit = static_cast<T>(margin_eps) * std::numeric_limits<T>::epsilon();
  const T nan = std::numeric_limits<T>::quiet_NaN();
  std::atomic<int64_t> next_chunk{0};
  auto work = [&]() {
    std::vector<T> centres(3 * n_col), segs(6 * n_col), lengths(n_col);
    for (;;) {
      const int64_t lo = kChunk * next_chunk.fetch_add(1, std::memory_order_relaxed);
      if (lo >= n_batch) return;
      const int64_t hi = std::min(n_batch, lo + kChunk);
      for (int64_t b = lo; b < hi; ++b) {
        const T* r = rot.typed_data() + dlgjk::offset(rot_op, batch, b);
        const T* t = trans.typed_data() + dlgjk::offset(trans_op, batch, b);
        const T* cen = center.typed_data() + dlgjk::offset(center_op, batch, b);
        const T* rad = radius.typed_data() + dlgjk::offset(radius_op, batch, b);
        const T* seg = segment.typed_data() + dlgjk::offset(seg_op, batch, b);
        const T* cap = capsule_radius.typed_data() + dlgjk::offset(cap_op, batch, b);
        const int32_t* ca = col_a.typed_data() + dlgjk::offset(ca_op, batch, b);
        const int32_t* cb = col_b.typed_data() + dlgjk::offset(cb_op, batch, b);
        T max_coord = -std::numeric_limits<T>::infinity();
        T max_radius = -std::numeric_limits<T>::infinity();
        for (int64_t c = 0; c < n_col; ++c) {
          T* m = centres.data() + 3 * c;
          T* s = segs.data() + 6 * c;
          pose_point(r + 9 * c, t + 3 * c, cen + 3 * c, m);
          pose_point(r + 9 * c, t + 3 * c, seg + 6 * c, s);
          pose_point(r + 9 * c, t + 3 * c, seg + 6 * c + 3, s + 3);
          T d[3] = {s[3] - s[0], s[4] - s[1], s[5] - s[2]};
          lengths[c] = norm3(d);
          for (int i = 0; i < 3; ++i) {
            max_coord = dlgjk::internal::nan_max(max_coord, std::abs(m[i]));
          }
          max_radius = dlgjk::internal::nan_max(max_radius, rad[c]);
        }
        const T scale = max_coord + max_radius;
        T* lo_out = lower->typed_data() + b * k;
        T* up_out = upper->typed_data() + b * k;
        for (int64_t p = 0; p < k; ++p) {
          const int32_t a = ca[p], bb = cb[p];
          if (a < 0 || a >= n_col || bb < 0 || bb >= n_col) {
            lo_out[p] = up_out[p] = nan;
            continue;
          }
          const T* ma = centres.data() + 3 * a;
          const T* mb = centres.data() + 3 * bb;
          T d[3] = {ma[0] - mb[0], ma[1] - mb[1], ma[2] - mb[2]};
          const T up = norm3(d);
          const T sphere = up - rad[a] - rad[bb];
          const T* sa = segs.data() + 6 * a;
          const T* sb = segs.data() + 6 * bb;
          const T margin = margin_unit * (lengths[a] + lengths[bb] + scale);
          const T capsule = segment_distance(sa, sa + 3, sb, sb + 3) - cap[a] - cap[bb] - margin;
          lo_out[p] = dlgjk::internal::nan_max(sphere, capsule);
          up_out[p] = up;
        }
      }
    }
  };

  dlgjk::run_parallel(dlgjk::thread_count(n_batch, kChunk), work);
  return ffi::Error::Success();
}

template <ffi::DataType DT>
auto bind() {
  return ffi::Ffi::Bind()
      .template Arg<ffi::Buffer<DT>>()        // rot
      .template Arg<ffi::Buffer<DT>>()        // trans
      .template Arg<ffi::Buffer<DT>>()        // center
      .template Arg<ffi::Buffer<DT>>()        // radius
      .template Arg<ffi::Buffer<DT>>()        // segment
      .template Arg<ffi::Buffer<DT>>()        // capsule_radius
      .template Arg<ffi::Buffer<ffi::S32>>()  // col_a
      .template Arg<ffi::Buffer<ffi::S32>>()  // col_b
      .template Attr<double>("margin_eps")
      .template Ret<ffi::Buffer<DT>>()   // lower
      .template Ret<ffi::Buffer<DT>>();  // upper
}

}  // namespace

#define DLGJK_EXPORT extern "C" __attribute__((visibility("default")))
DLGJK_EXPORT XLA_FFI_Error* DlgjkPairBoundsF32(XLA_FFI_CallFrame* call_frame);
DLGJK_EXPORT XLA_FFI_Error* DlgjkPairBoundsF64(XLA_FFI_CallFrame* call_frame);

XLA_FFI_DEFINE_HANDLER_SYMBOL(DlgjkPairBoundsF32, pair_bounds<ffi::F32>, bind<ffi::F32>());
XLA_FFI_DEFINE_HANDLER_SYMBOL(DlgjkPairBoundsF64, pair_bounds<ffi::F64>, bind<ffi::F64>());
