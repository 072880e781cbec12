// XLA FFI lowering (CPU) of dlgjk_jax._src.geometry.posed and .posed_signed: GJK
// distances, and signed distances (GJK, then EPA inside), between posed colliders, one
// query per (collider A, pose A, collider B, pose B), the poses read by index from
// pose tables.
//
// The JAX functions `posed_gjk` (dlgjk_jax/_src/geometry/posed.py) and
// `posed_signed_distance` (posed_signed.py) are the contracts; this file is their CPU
// lowering, called through `jax.ffi.ffi_call` with targets "dlgjk_posed_gjk_f32" /
// "_f64" (handler symbols DlgjkPosedGjkF32, DlgjkPosedGjkF64) and
// "dlgjk_posed_signed_f32" / "_f64" (DlgjkPosedSignedF32, DlgjkPosedSignedF64). The
// maths of one query is gjk_math.h and epa_math.h.
//
// Operands of both (B... = batch axes that `jax.vmap` adds with
// vmap_method="expand_dims": each operand's batch axis has either the full size or 1,
// which broadcasts; the results have the full batch shape):
//   table   (B..., C, V, 3) T    every collider's vertices in its link frame, metres
//   col_a   (B..., M) int32      collider index of each query's shape A
//   rot_a   (B..., P_a, 3, 3) T  pose table of shape A: world = rot_a @ p + trans_a
//   trans_a (B..., P_a, 3) T     metres
//   col_b, rot_b, trans_b        the same for shape B (P_b poses)
//   need    (B..., M) bool       queries to run
//   pose_a  (B..., M) int32      index into rot_a / trans_a of each query's pose of A
//   pose_b  (B..., M) int32      the same for B
// posed_gjk's attributes: iterations (int64 >= 1, the GJK iteration bound),
// tolerance_eps and relative_gap_eps (float64, gjk_distance.TOLERANCE_EPS and
// RELATIVE_GAP_EPS, passed so that each rule is defined once), check_only (bool),
// free_tolerance (float64, metres; read only with check_only).
// Its results: distance (B..., M) T, lower_bound (B..., M) T, converged (B..., M) bool,
//   ia, ib (B..., M, 4) int32, lam (B..., M, 4) T, iterations (B..., M) int32.
// posed_signed's attributes: iterations, epa_iterations (int64 >= 1), horizon (int64,
// epa.HORIZON), tolerance_eps, relative_gap_eps, axis and ring (3 float64 each,
// epa._AXIS and epa._RING_ANGLES).
// Its results: signed_distance (B..., M) T, lower_bound (B..., M) T, converged
//   (B..., M) bool, ia, ib (B..., M, 4) int32, lam (B..., M, 4) T: the face that gives
//   the value (GJK's simplex, or EPA's nearest face and a 4th weight 0).
// A query with need false gets distance +inf, lower bound +inf, converged true,
// (posed_gjk: 0 iterations), ia = ib = 0, lam = 0; one whose collider index is outside
// [0, C), whose pose index is outside [0, P_a) or [0, P_b), or with a non-finite posed
// vertex, gets distance NaN, lower bound 0, not converged.
//
// Threads: the B... x M queries are shared, in chunks of 64 taken from an atomic
// counter, by T threads (the calling thread and T - 1 std::threads started per
// call): T = DLGJK_THREADS if that environment variable is an integer >= 1, else
// std::thread::hardware_concurrency(), and at most one thread per 64 queries;
// T = 1 runs inline. No global mutable state; every call is independent, so XLA
// may run several at once.
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <system_error>
#include <thread>
#include <utility>
#include <vector>

#include "ffi_batch.h"
#include "gjk_math.h"
#include "posed_query.h"
#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;

namespace {

using dlgjk::PosedOperands;
using dlgjk::Query;

template <ffi::DataType DT>
ffi::Error posed_gjk(ffi::Buffer<DT> table, ffi::Buffer<ffi::S32> col_a, ffi::Buffer<DT> rot_a,
                     ffi::Buffer<DT> trans_a, ffi::Buffer<ffi::S32> col_b,
                     ffi::Buffer<DT> rot_b, ffi::Buffer<DT> trans_b,
                     ffi::Buffer<ffi::PRED> need, ffi::Buffer<ffi::S32> pose_a,
                     ffi::Buffer<ffi::S32> pose_b, int64_t iterations, double tolerance_eps,
                     double relative_gap_eps, bool check_only, double free_tolerance,
                     ffi::ResultBuffer<DT> distance,
                     ffi::ResultBuffer<DT> lower_bound,
                     ffi::ResultBuffer<ffi::PRED> converged,
                     ffi::ResultBuffer<ffi::S32> ia, ffi::ResultBuffer<ffi::S32> ib,
                     ffi::ResultBuffer<DT> lam, ffi::ResultBuffer<ffi::S32> used) {
  using T = ffi::NativeType<DT>;
  if (iterations < 1) return ffi::Error::InvalidArgument("posed_gjk: iterations must be >= 1");
  const dlgjk::Rules<T> rules{iterations, static_cast<T>(tolerance_eps),
                              static_cast<T>(relative_gap_eps), check_only,
                              static_cast<T>(free_tolerance)};
  auto make_worker = [&]() {
    return [&](int64_t q, Query kind, const dlgjk::PosedHull<T>* a,
               const dlgjk::ColliderInfo<T>* info_a, const dlgjk::PosedHull<T>* b,
               const dlgjk::ColliderInfo<T>* info_b) {
      dlgjk::QueryResult<T> res;
      if (kind == Query::kSkipped) {
        res = dlgjk::skipped_query<T>();
      } else if (kind == Query::kUncertain) {
        res = dlgjk::uncertain_query<T>();
      } else {
        res = dlgjk::posed_query(*a, *info_a, *b, *info_b, rules);
      }
      distance->typed_data()[q] = res.distance;
      lower_bound->typed_data()[q] = res.lower_bound;
      converged->typed_data()[q] = res.converged;
      used->typed_data()[q] = res.iterations;
      dlgjk::write_face<DT>(q, res, ia, ib, lam);
    };
  };
  const PosedOperands<DT> in{table, col_a, rot_a, trans_a, col_b, rot_b, trans_b, need,
                             pose_a, pose_b};
  return dlgjk::each_query<DT>(
      "posed_gjk", in, distance->dimensions(),
      {{"lower_bound", lower_bound->dimensions()},
       {"converged", converged->dimensions()},
       {"iterations", used->dimensions()}},
      {{"ia", ia->dimensions()}, {"ib", ib->dimensions()}, {"lam", lam->dimensions()}},
      make_worker);
}

template <ffi::DataType DT>
auto bind() {
  return dlgjk::bind_operands<DT>()
      .template Attr<int64_t>("iterations")
      .template Attr<double>("tolerance_eps")
      .template Attr<double>("relative_gap_eps")
      .template Attr<bool>("check_only")
      .template Attr<double>("free_tolerance")
      .template Ret<ffi::Buffer<DT>>()         // distance
      .template Ret<ffi::Buffer<DT>>()         // lower_bound
      .template Ret<ffi::Buffer<ffi::PRED>>()  // converged
      .template Ret<ffi::Buffer<ffi::S32>>()   // ia
      .template Ret<ffi::Buffer<ffi::S32>>()   // ib
      .template Ret<ffi::Buffer<DT>>()         // lam
      .template Ret<ffi::Buffer<ffi::S32>>();  // iterations
}

}  // namespace

// The handlers, exported from a library built with -fvisibility=hidden.
#define DLGJK_EXPORT extern "C" __attribute__((visibility("default")))
DLGJK_EXPORT XLA_FFI_Error* DlgjkPosedGjkF32(XLA_FFI_CallFrame* call_frame);
DLGJK_EXPORT XLA_FFI_Error* DlgjkPosedGjkF64(XLA_FFI_CallFrame* call_frame);

XLA_FFI_DEFINE_HANDLER_SYMBOL(DlgjkPosedGjkF32, posed_gjk<ffi::F32>, bind<ffi::F32>());
XLA_FFI_DEFINE_HANDLER_SYMBOL(DlgjkPosedGjkF64, posed_gjk<ffi::F64>, bind<ffi::F64>());

// A Python module only so that setuptools builds, installs and finds the library
// like any extension (`dlgjk_jax._src.geometry._gjk_native`); the handlers are read from
// it with ctypes. KERNEL_VERSION changes whenever the FFI signature or the rules of
// its results do, so a stale build is refused rather than called with the wrong
// operands or trusted for the wrong values.
static struct PyModuleDef kModule = {
    PyModuleDef_HEAD_INIT, "_gjk_native",
    "XLA FFI handlers DlgjkPosedGjkF32/F64 of dlgjk_jax._src.geometry.posed, "
    "DlgjkPosedSignedF32/F64 of dlgjk_jax._src.geometry.posed_signed, "
    "DlgjkPairBoundsF32/F64 of dlgjk_jax._src.geometry.pair_bounds, "
    "DlgjkGroupedCheckF32/F64 of dlgjk_jax._src.geometry.grouped and "
    "DlgjkLinkPosesF32/F64 of dlgjk_jax._src.robots.kinematics and "
    "DlgjkDlnetLogitsF32 of dlgjk_jax._src.learning.dlnet (load with ctypes).",
    -1, nullptr, nullptr, nullptr, nullptr, nullptr};

PyMODINIT_FUNC PyInit__gjk_native(void) {
  PyObject* module = PyModule_Create(&kModule);
  if (module != nullptr && PyModule_AddIntConstant(module, "KERNEL_VERSION", 9) < 0) {
    Py_DECREF(module);
    return nullptr;
  }
  return module;
}
