// XLA FFI lowering (CPU) of dlgjk_jax._src.geometry.grouped: the check of one state's
// groups of collider pairs (a robot's arm pairs), fused: the pair bounds, both GJK
// rounds and the reduction per group, in one pass per state.
//
// The JAX function `grouped_check` (dlgjk_jax/_src/geometry/grouped.py) is the contract;
// this file is its CPU lowering, called through `jax.ffi.ffi_call` with targets
// "dlgjk_grouped_check_f32" / "dlgjk_grouped_check_f64" (handler symbols
// DlgjkGroupedCheckF32, DlgjkGroupedCheckF64). The work of one state is
// grouped_math.h (shared with the direct entry of direct.cc), the maths of one GJK
// query gjk_math.h, that of the bounds bounds_math.h.
//
// Operands (B... = batch axes that `jax.vmap` adds with vmap_method="expand_dims":
// each operand's batch axis has either the full size or 1, which broadcasts):
//   table          (B..., C, V, 3) T  every collider's vertices in its link frame, metres
//   center         (B..., C, 3) T     bounding-sphere centres (vertex means), link frame
//   radius         (B..., C) T        bounding-sphere radii, metres
//   segment        (B..., C, 2, 3) T  bounding-capsule segment ends, link frame
//   capsule_radius (B..., C) T        bounding-capsule radii, metres
//   rot            (B..., C, 3, 3) T  every collider's pose: world = rot @ p + trans
//   trans          (B..., C, 3) T     metres
//   col_a, col_b   (B..., K) int32    the collider pairs, indices in [0, C)
//   owner          (B..., K) int32    each pair's group, in [0, G)
//   check          (B..., G) bool     the groups to check
// Attributes: iterations (int64 >= 1), tolerance_eps, relative_gap_eps, margin_eps
// (float64, the constants of gjk_distance.py and capsule.py, passed so that each is
// defined once), free_tolerance (float64, metres), check_only (bool).
// Results: distance (B..., G) T, lower_bound (B..., G) T, collide (B..., G) bool,
//   converged (B..., G) bool.
//
// Distance mode (check_only false), per state, exactly the rounds of
// dlgjk_jax._src.checking.exact.check_chunk:
//   1. every pair's lower bound (bounds_math.h);
//   2. round 1: per checked group, GJK on its first pair of smallest lower bound (a NaN
//      bound is smallest, as jnp.argmin has it), giving d1;
//   3. round 2: GJK on the group's other pairs whose lower bound is not > d1 or not
//      finite, unless d1 == 0 (the group's minimum is 0 and it collides);
//   4. per group: distance = min of the GJK distances that ran, lower_bound = min over
//      its pairs of the GJK bound where GJK ran, else the pair bound, converged = every
//      GJK that ran converged, collide = some pair is not certified free (converged and
//      lower bound > free_tolerance). NaN propagates through both minima.
// Check mode (check_only true): per checked group, in order, GJK in check mode
// (gjk_math.h: a query stops once its separation is certified) on each pair whose
// lower bound is not > free_tolerance; the state stops at its first pair that is not
// certified free. distance is NaN (not computed); lower_bound is the minimum of the
// pair and GJK bounds seen; the group where the state stopped, and every later
// checked group, has collide true and converged false (not certified), so the state
// collides exactly when some collide is true.
// A group not in `check`: distance +inf, lower bound +inf, collide false, converged
// true (as a group without pairs). A pair with a collider index outside [0, C) has
// bound NaN and GJK result NaN / 0 / not converged: its group collides. An `owner`
// outside [0, G) is refused (an error, before any work).
//
// Threads: the states are shared, in chunks of kChunk from an atomic counter, by
// dlgjk::thread_count threads (the calling thread and the rest started per call). Each
// thread owns its scratch buffers; no global mutable state.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "ffi_batch.h"
#include "grouped_math.h"
#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;

namespace {

constexpr int64_t kChunk = 4;  // states per unit of work

using dlgjk::StateCheck;

template <ffi::DataType DT>
ffi::Error grouped_check(ffi::Buffer<DT> table, ffi::Buffer<DT> center, ffi::Buffer<DT> radius,
                         ffi::Buffer<DT> segment, ffi::Buffer<DT> capsule_radius,
                         ffi::Buffer<DT> rot, ffi::Buffer<DT> trans,
                         ffi::Buffer<ffi::S32> col_a, ffi::Buffer<ffi::S32> col_b,
                         ffi::Buffer<ffi::S32> owner, ffi::Buffer<ffi::PRED> check,
                         int64_t iterations, double tolerance_eps, double relative_gap_eps,
                         double margin_eps, double free_tolerance, bool check_only,
                         ffi::ResultBuffer<DT> distance, ffi::ResultBuffer<DT> lower_bound,
                         ffi::ResultBuffer<ffi::PRED> collide,
                         ffi::ResultBuffer<ffi::PRED> converged) {
  using T = ffi::NativeType<DT>;
  const char* who = "grouped_check";
  if (iterations < 1) return ffi::Error::InvalidArgument("grouped_check: iterations must be >= 1");
  auto out_dims = distance->dimensions();
  if (out_dims.size() < 1) return ffi::Error::InvalidArgument("grouped_check: distance rank < 1");
  const std::vector<int64_t> batch(out_dims.begin(), out_dims.end() - 1);
  const int64_t n_groups = out_dims[out_dims.size() - 1];

  dlgjk::Batched t_op, cen_op, rad_op, seg_op, cap_op, rot_op, trans_op, ca_op, cb_op, own_op,
      check_op, unused;
  std::vector<int64_t> table_dims, pair_dims;
  ffi::Error err =
      dlgjk::batch_strides(who, "table", table.dimensions(), batch, {-1, -1, 3}, &t_op, &table_dims);
  if (err.failure()) return err;
  const int64_t n_col = table_dims[0], n_vert = table_dims[1];
  err = dlgjk::batch_strides(who, "col_a", col_a.dimensions(), batch, {-2}, &ca_op, &pair_dims);
  if (err.failure()) return err;
  const int64_t n_pairs = pair_dims[0];
  err = dlgjk::check_operands(who, batch, {
      {"center", center.dimensions(), {n_col, 3}, &cen_op},
      {"radius", radius.dimensions(), {n_col}, &rad_op},
      {"segment", segment.dimensions(), {n_col, 2, 3}, &seg_op},
      {"capsule_radius", capsule_radius.dimensions(), {n_col}, &cap_op},
      {"rot", rot.dimensions(), {n_col, 3, 3}, &rot_op},
      {"trans", trans.dimensions(), {n_col, 3}, &trans_op},
      {"col_b", col_b.dimensions(), {n_pairs}, &cb_op},
      {"owner", owner.dimensions(), {n_pairs}, &own_op},
      {"check", check.dimensions(), {n_groups}, &check_op},
      {"lower_bound", lower_bound->dimensions(), {n_groups}, &unused},
      {"collide", collide->dimensions(), {n_groups}, &unused},
      {"converged", converged->dimensions(), {n_groups}, &unused},
  });
  if (err.failure()) return err;
  for (size_t i = 0; i < owner.element_count(); ++i) {
    const int32_t g = owner.typed_data()[i];
    if (g < 0 || g >= n_groups) {
      return ffi::Error::InvalidArgument("grouped_check: owner holds group " + std::to_string(g) +
                                         " outside [0, " + std::to_string(n_groups) + ")");
    }
  }
  int64_t n_batch = 1;
  for (int64_t d : batch) n_batch *= d;
  if (n_batch * n_groups == 0) return ffi::Error::Success();

  const int64_t slice = n_col * n_vert * 3;
  const dlgjk::HullTable<T> hulls(table.typed_data(), table.element_count() / slice, n_col,
                                  n_vert);
  const dlgjk::Rules<T> rules{iterations, static_cast<T>(tolerance_eps),
                              static_cast<T>(relative_gap_eps), check_only,
                              static_cast<T>(free_tolerance)};
  std::atomic<int64_t> next_chunk{0};
  auto work = [&]() {
    StateCheck<T> state(hulls, rules, n_col, n_pairs, n_groups, margin_eps,
                        static_cast<T>(free_tolerance));
    for (;;) {
      const int64_t lo = kChunk * next_chunk.fetch_add(1, std::memory_order_relaxed);
      if (lo >= n_batch) return;
      const int64_t hi = std::min(n_batch, lo + kChunk);
      for (int64_t b = lo; b < hi; ++b) {
        using dlgjk::offset;
        const typename StateCheck<T>::Pose pose{
            offset(t_op, batch, b) / slice, rot.typed_data() + offset(rot_op, batch, b),
            trans.typed_data() + offset(trans_op, batch, b),
            col_a.typed_data() + offset(ca_op, batch, b),
            col_b.typed_data() + offset(cb_op, batch, b)};
        const dlgjk::bounds::Shapes<T> shapes{
            center.typed_data() + offset(cen_op, batch, b),
            radius.typed_data() + offset(rad_op, batch, b),
            segment.typed_data() + offset(seg_op, batch, b),
            capsule_radius.typed_data() + offset(cap_op, batch, b)};
        state.bounds(pose, shapes);
        const int32_t* own = owner.typed_data() + offset(own_op, batch, b);
        const bool* chk = check.typed_data() + offset(check_op, batch, b);
        const int64_t out = b * n_groups;
        const auto mode = check_only ? &StateCheck<T>::verdicts : &StateCheck<T>::distances;
        (state.*mode)(pose, own, chk, distance->typed_data() + out, lower_bound->typed_data() + out,
            collide->typed_data() + out, converged->typed_data() + out);
      }
    }
  };

  dlgjk::run_parallel(dlgjk::thread_count(n_batch, kChunk), work);
  return ffi::Error::Success();
}

template <ffi::DataType DT>
auto bind() {
  return ffi::Ffi::Bind()
      .template Arg<ffi::Buffer<DT>>()         // table
      .template Arg<ffi::Buffer<DT>>()         // center
      .template Arg<ffi::Buffer<DT>>()         // radius
      .template Arg<ffi::Buffer<DT>>()         // segment
      .template Arg<ffi::Buffer<DT>>()         // capsule_radius
      .template Arg<ffi::Buffer<DT>>()         // rot
      .template Arg<ffi::Buffer<DT>>()         // trans
      .template Arg<ffi::Buffer<ffi::S32>>()   // col_a
      .template Arg<ffi::Buffer<ffi::S32>>()   // col_b
      .template Arg<ffi::Buffer<ffi::S32>>()   // owner
      .template Arg<ffi::Buffer<ffi::PRED>>()  // check
      .template Attr<int64_t>("iterations")
      .template Attr<double>("tolerance_eps")
      .template Attr<double>("relative_gap_eps")
      .template Attr<double>("margin_eps")
      .template Attr<double>("free_tolerance")
      .template Attr<bool>("check_only")
      .template Ret<ffi::Buffer<DT>>()          // distance
      .template Ret<ffi::Buffer<DT>>()          // lower_bound
      .template Ret<ffi::Buffer<ffi::PRED>>()   // collide
      .template Ret<ffi::Buffer<ffi::PRED>>();  // converged
}

}  // namespace

#define DLGJK_EXPORT extern "C" __attribute__((visibility("default")))
DLGJK_EXPORT XLA_FFI_Error* DlgjkGroupedCheckF32(XLA_FFI_CallFrame* call_frame);
DLGJK_EXPORT XLA_FFI_Error* DlgjkGroupedCheckF64(XLA_FFI_CallFrame* call_frame);

XLA_FFI_DEFINE_HANDLER_SYMBOL(DlgjkGroupedCheckF32, grouped_check<ffi::F32>, bind<ffi::F32>());
XLA_FFI_DEFINE_HANDLER_SYMBOL(DlgjkGroupedCheckF64, grouped_check<ffi::F64>, bind<ffi::F64>());
