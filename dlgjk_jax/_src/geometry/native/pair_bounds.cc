// XLA FFI lowering (CPU) of dlgjk_jax._src.geometry.pair_bounds: the broadphase bounds of
// collider pairs, one (lower, upper) per (state, collider pair).
//
// The JAX function `pair_bounds` (dlgjk_jax/_src/geometry/pair_bounds.py) is the contract;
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
#include "bounds_math.h"
#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;

namespace {

constexpr int64_t kChunk = 8;  // batch elements (states) per unit of work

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
  err = dlgjk::check_operands(who, batch, {
      {"trans", trans.dimensions(), {n_col, 3}, &trans_op},
      {"center", center.dimensions(), {n_col, 3}, &center_op},
      {"radius", radius.dimensions(), {n_col}, &radius_op},
      {"segment", segment.dimensions(), {n_col, 2, 3}, &seg_op},
      {"capsule_radius", capsule_radius.dimensions(), {n_col}, &cap_op},
      {"col_a", col_a.dimensions(), {k}, &ca_op},
      {"col_b", col_b.dimensions(), {k}, &cb_op},
      {"upper", upper->dimensions(), {k}, &unused},
  });
  if (err.failure()) return err;
  int64_t n_batch = 1;
  for (int64_t d : batch) n_batch *= d;
  if (n_batch * k == 0) return ffi::Error::Success();

  const T nan = std::numeric_limits<T>::quiet_NaN();
  std::atomic<int64_t> next_chunk{0};
  auto work = [&]() {
    dlgjk::bounds::Posed<T> posed(n_col, margin_eps);
    for (;;) {
      const int64_t lo = kChunk * next_chunk.fetch_add(1, std::memory_order_relaxed);
      if (lo >= n_batch) return;
      const int64_t hi = std::min(n_batch, lo + kChunk);
      for (int64_t b = lo; b < hi; ++b) {
        const dlgjk::bounds::Shapes<T> shapes{
            center.typed_data() + dlgjk::offset(center_op, batch, b),
            radius.typed_data() + dlgjk::offset(radius_op, batch, b),
            segment.typed_data() + dlgjk::offset(seg_op, batch, b),
            capsule_radius.typed_data() + dlgjk::offset(cap_op, batch, b)};
        const int32_t* ca = col_a.typed_data() + dlgjk::offset(ca_op, batch, b);
        const int32_t* cb = col_b.typed_data() + dlgjk::offset(cb_op, batch, b);
        posed.pose(shapes, rot.typed_data() + dlgjk::offset(rot_op, batch, b),
                   trans.typed_data() + dlgjk::offset(trans_op, batch, b));
        T* lo_out = lower->typed_data() + b * k;
        T* up_out = upper->typed_data() + b * k;
        for (int64_t p = 0; p < k; ++p) {
          const int32_t a = ca[p], bb = cb[p];
          if (a < 0 || a >= n_col || bb < 0 || bb >= n_col) {
            lo_out[p] = up_out[p] = nan;
          } else {
            posed.pair(shapes, a, bb, lo_out + p, up_out + p);
          }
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
