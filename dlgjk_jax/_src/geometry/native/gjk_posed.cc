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
#include "epa_math.h"
#include "gjk_math.h"
#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;

namespace {

constexpr int64_t kChunk = 64;  // queries per unit of work (and per thread, at least)

using dlgjk::batch_strides;
using dlgjk::Batched;
using dlgjk::offset;

// The operands every handler of this file takes (`posed.checked_operands`).
template <ffi::DataType DT>
struct PosedOperands {
  ffi::Buffer<DT> table;
  ffi::Buffer<ffi::S32> col_a;
  ffi::Buffer<DT> rot_a, trans_a;
  ffi::Buffer<ffi::S32> col_b;
  ffi::Buffer<DT> rot_b, trans_b;
  ffi::Buffer<ffi::PRED> need;
  ffi::Buffer<ffi::S32> pose_a, pose_b;
};

// What a query is, for the per-query functions of `each_query`.
enum class Query { kSkipped, kUncertain, kRun };

// Checks the operands against the batch shape of `first` (B..., M) (and the other
// results' dimensions: name, dims, trailing dims), prepares the hull table, and calls
// `make_worker()` once per thread; each worker is then called as
// worker(q, kind, a, info_a, b, info_b) for its queries q in [0, B... x M), the hulls
// valid only where kind is kRun.
template <ffi::DataType DT, typename MakeWorker>
ffi::Error each_query(const char* who, const PosedOperands<DT>& in,
                      ffi::AnyBuffer::Dimensions first,
                      std::initializer_list<std::pair<const char*, ffi::AnyBuffer::Dimensions>>
                          results_with_m,
                      std::initializer_list<std::pair<const char*, ffi::AnyBuffer::Dimensions>>
                          results_with_m4,
                      MakeWorker make_worker) {
  using T = ffi::NativeType<DT>;
  const std::string name(who);
  if (first.size() < 1) return ffi::Error::InvalidArgument(name + ": result rank < 1");
  const std::vector<int64_t> batch(first.begin(), first.end() - 1);
  const int64_t m = first[first.size() - 1];

  Batched t_op, ca_op, ra_op, ta_op, cb_op, rb_op, tb_op, need_op, pa_op, pb_op, unused;
  std::vector<int64_t> table_dims, rot_a_dims, rot_b_dims;
  ffi::Error err = batch_strides(who, "table", in.table.dimensions(), batch, {-1, -1, 3},
                                 &t_op, &table_dims);
  if (err.failure()) return err;
  const int64_t n_col = table_dims[0], n_vert = table_dims[1];
  err = batch_strides(who, "rot_a", in.rot_a.dimensions(), batch, {-2, 3, 3}, &ra_op,
                      &rot_a_dims);
  if (err.failure()) return err;
  err = batch_strides(who, "rot_b", in.rot_b.dimensions(), batch, {-2, 3, 3}, &rb_op,
                      &rot_b_dims);
  if (err.failure()) return err;
  const int64_t n_pose_a = rot_a_dims[0], n_pose_b = rot_b_dims[0];
  err = dlgjk::check_operands(who, batch, {
      {"col_a", in.col_a.dimensions(), {m}, &ca_op},
      {"trans_a", in.trans_a.dimensions(), {n_pose_a, 3}, &ta_op},
      {"col_b", in.col_b.dimensions(), {m}, &cb_op},
      {"trans_b", in.trans_b.dimensions(), {n_pose_b, 3}, &tb_op},
      {"need", in.need.dimensions(), {m}, &need_op},
      {"pose_a", in.pose_a.dimensions(), {m}, &pa_op},
      {"pose_b", in.pose_b.dimensions(), {m}, &pb_op},
  });
  if (err.failure()) return err;
  for (const auto& r : results_with_m) {
    err = batch_strides(who, r.first, r.second, batch, {m}, &unused);
    if (err.failure()) return err;
  }
  for (const auto& r : results_with_m4) {
    err = batch_strides(who, r.first, r.second, batch, {m, 4}, &unused);
    if (err.failure()) return err;
  }
  int64_t n_batch = 1;
  for (int64_t d : batch) n_batch *= d;
  const int64_t queries = n_batch * m;
  if (queries == 0) return ffi::Error::Success();

  // Per-collider data of every table slice (one slice unless the table is batched).
  const int64_t slice = n_col * n_vert * 3;
  const dlgjk::HullTable<T> hulls(in.table.typed_data(), in.table.element_count() / slice,
                                  n_col, n_vert);
  std::atomic<int64_t> next_chunk{0};
  auto work = [&]() {
    auto worker = make_worker();
    int64_t b_cached = -1;
    int64_t o_t = 0, o_ca = 0, o_ra = 0, o_ta = 0, o_cb = 0, o_rb = 0, o_tb = 0, o_need = 0;
    int64_t o_pa = 0, o_pb = 0;
    for (;;) {
      const int64_t lo = kChunk * next_chunk.fetch_add(1, std::memory_order_relaxed);
      if (lo >= queries) return;
      const int64_t hi = std::min(queries, lo + kChunk);
      for (int64_t q = lo; q < hi; ++q) {
        const int64_t b = q / m, j = q % m;
        if (b != b_cached) {
          b_cached = b;
          o_t = offset(t_op, batch, b);
          o_ca = offset(ca_op, batch, b);
          o_ra = offset(ra_op, batch, b);
          o_ta = offset(ta_op, batch, b);
          o_cb = offset(cb_op, batch, b);
          o_rb = offset(rb_op, batch, b);
          o_tb = offset(tb_op, batch, b);
          o_need = offset(need_op, batch, b);
          o_pa = offset(pa_op, batch, b);
          o_pb = offset(pb_op, batch, b);
        }
        const int32_t ka = in.col_a.typed_data()[o_ca + j];
        const int32_t kb = in.col_b.typed_data()[o_cb + j];
        const int32_t pa = in.pose_a.typed_data()[o_pa + j];
        const int32_t pb = in.pose_b.typed_data()[o_pb + j];
        if (!in.need.typed_data()[o_need + j]) {
          worker(q, Query::kSkipped, nullptr, nullptr, nullptr, nullptr);
        } else if (ka < 0 || ka >= n_col || kb < 0 || kb >= n_col || pa < 0 ||
                   pa >= n_pose_a || pb < 0 || pb >= n_pose_b) {
          worker(q, Query::kUncertain, nullptr, nullptr, nullptr, nullptr);
        } else {
          const int64_t s = o_t / slice;
          const auto a = hulls.posed(s, ka, in.rot_a.typed_data() + o_ra + 9 * int64_t{pa},
                                     in.trans_a.typed_data() + o_ta + 3 * int64_t{pa});
          const auto b_hull =
              hulls.posed(s, kb, in.rot_b.typed_data() + o_rb + 9 * int64_t{pb},
                          in.trans_b.typed_data() + o_tb + 3 * int64_t{pb});
          worker(q, Query::kRun, &a, &hulls.info(s, ka), &b_hull, &hulls.info(s, kb));
        }
      }
    }
  };

  dlgjk::run_parallel(dlgjk::thread_count(queries, kChunk), work);
  return ffi::Error::Success();
}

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
      for (int k = 0; k < 4; ++k) {
        ia->typed_data()[4 * q + k] = res.ia[k];
        ib->typed_data()[4 * q + k] = res.ib[k];
        lam->typed_data()[4 * q + k] = res.lam[k];
      }
    };
  };
  const PosedOperands<DT> in{table, col_a, rot_a, trans_a, col_b, rot_b, trans_b, need,
                             pose_a, pose_b};
  return each_query<DT>(
      "posed_gjk", in, distance->dimensions(),
      {{"lower_bound", lower_bound->dimensions()},
       {"converged", converged->dimensions()},
       {"iterations", used->dimensions()}},
      {{"ia", ia->dimensions()}, {"ib", ib->dimensions()}, {"lam", lam->dimensions()}},
      make_worker);
}

template <ffi::DataType DT>
ffi::Error posed_signed(ffi::Buffer<DT> table, ffi::Buffer<ffi::S32> col_a,
                        ffi::Buffer<DT> rot_a, ffi::Buffer<DT> trans_a,
                        ffi::Buffer<ffi::S32> col_b, ffi::Buffer<DT> rot_b,
                        ffi::Buffer<DT> trans_b, ffi::Buffer<ffi::PRED> need,
                        ffi::Buffer<ffi::S32> pose_a, ffi::Buffer<ffi::S32> pose_b,
                        int64_t iterations, int64_t epa_iterations, int64_t horizon,
                        double tolerance_eps, double relative_gap_eps,
                        ffi::Span<const double> axis, ffi::Span<const double> ring,
                        ffi::ResultBuffer<DT> signed_distance,
                        ffi::ResultBuffer<DT> lower_bound,
                        ffi::ResultBuffer<ffi::PRED> converged,
                        ffi::ResultBuffer<ffi::S32> ia, ffi::ResultBuffer<ffi::S32> ib,
                        ffi::ResultBuffer<DT> lam) {
  using T = ffi::NativeType<DT>;
  if (iterations < 1 || epa_iterations < 1 || horizon < 3) {
    return ffi::Error::InvalidArgument(
        "posed_signed: iterations and epa_iterations must be >= 1, horizon >= 3");
  }
  if (axis.size() != 3 || ring.size() != 3) {
    return ffi::Error::InvalidArgument("posed_signed: axis and ring must hold 3 values");
  }
  const dlgjk::Rules<T> rules{iterations, static_cast<T>(tolerance_eps),
                              static_cast<T>(relative_gap_eps), false, T(0)};
  const dlgjk::EpaRules<T> epa{epa_iterations, horizon, static_cast<T>(relative_gap_eps),
                               {axis[0], axis[1], axis[2]}, {ring[0], ring[1], ring[2]}};
  auto make_worker = [&]() {
    return [&, poly = dlgjk::Polytope<T>(epa_iterations, horizon)](
               int64_t q, Query kind, const dlgjk::PosedHull<T>* a,
               const dlgjk::ColliderInfo<T>* info_a, const dlgjk::PosedHull<T>* b,
               const dlgjk::ColliderInfo<T>* info_b) mutable {
      dlgjk::SignedResult<T> res;
      if (kind == Query::kSkipped) {
        res = dlgjk::skipped_signed<T>();
      } else if (kind == Query::kUncertain) {
        res = dlgjk::uncertain_signed<T>();
      } else {
        res = dlgjk::signed_query(*a, *info_a, *b, *info_b, rules, epa, &poly);
      }
      signed_distance->typed_data()[q] = res.signed_distance;
      lower_bound->typed_data()[q] = res.lower_bound;
      converged->typed_data()[q] = res.converged;
      for (int k = 0; k < 4; ++k) {
        ia->typed_data()[4 * q + k] = res.ia[k];
        ib->typed_data()[4 * q + k] = res.ib[k];
        lam->typed_data()[4 * q + k] = res.lam[k];
      }
    };
  };
  const PosedOperands<DT> in{table, col_a, rot_a, trans_a, col_b, rot_b, trans_b, need,
                             pose_a, pose_b};
  return each_query<DT>(
      "posed_signed", in, signed_distance->dimensions(),
      {{"lower_bound", lower_bound->dimensions()},
       {"converged", converged->dimensions()}},
      {{"ia", ia->dimensions()}, {"ib", ib->dimensions()}, {"lam", lam->dimensions()}},
      make_worker);
}

// The operands of `PosedOperands`, in order.
template <ffi::DataType DT>
auto bind_operands() {
  return ffi::Ffi::Bind()
      .template Arg<ffi::Buffer<DT>>()          // table
      .template Arg<ffi::Buffer<ffi::S32>>()    // col_a
      .template Arg<ffi::Buffer<DT>>()          // rot_a
      .template Arg<ffi::Buffer<DT>>()          // trans_a
      .template Arg<ffi::Buffer<ffi::S32>>()    // col_b
      .template Arg<ffi::Buffer<DT>>()          // rot_b
      .template Arg<ffi::Buffer<DT>>()          // trans_b
      .template Arg<ffi::Buffer<ffi::PRED>>()   // need
      .template Arg<ffi::Buffer<ffi::S32>>()    // pose_a
      .template Arg<ffi::Buffer<ffi::S32>>();   // pose_b
}

template <ffi::DataType DT>
auto bind() {
  return bind_operands<DT>()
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

template <ffi::DataType DT>
auto bind_signed() {
  return bind_operands<DT>()
      .template Attr<int64_t>("iterations")
      .template Attr<int64_t>("epa_iterations")
      .template Attr<int64_t>("horizon")
      .template Attr<double>("tolerance_eps")
      .template Attr<double>("relative_gap_eps")
      .template Attr<ffi::Span<const double>>("axis")
      .template Attr<ffi::Span<const double>>("ring")
      .template Ret<ffi::Buffer<DT>>()         // signed_distance
      .template Ret<ffi::Buffer<DT>>()         // lower_bound
      .template Ret<ffi::Buffer<ffi::PRED>>()  // converged
      .template Ret<ffi::Buffer<ffi::S32>>()   // ia
      .template Ret<ffi::Buffer<ffi::S32>>()   // ib
      .template Ret<ffi::Buffer<DT>>();        // lam
}

}  // namespace

// The handlers, exported from a library built with -fvisibility=hidden.
#define DLGJK_EXPORT extern "C" __attribute__((visibility("default")))
DLGJK_EXPORT XLA_FFI_Error* DlgjkPosedGjkF32(XLA_FFI_CallFrame* call_frame);
DLGJK_EXPORT XLA_FFI_Error* DlgjkPosedGjkF64(XLA_FFI_CallFrame* call_frame);
DLGJK_EXPORT XLA_FFI_Error* DlgjkPosedSignedF32(XLA_FFI_CallFrame* call_frame);
DLGJK_EXPORT XLA_FFI_Error* DlgjkPosedSignedF64(XLA_FFI_CallFrame* call_frame);

XLA_FFI_DEFINE_HANDLER_SYMBOL(DlgjkPosedGjkF32, posed_gjk<ffi::F32>, bind<ffi::F32>());
XLA_FFI_DEFINE_HANDLER_SYMBOL(DlgjkPosedGjkF64, posed_gjk<ffi::F64>, bind<ffi::F64>());
XLA_FFI_DEFINE_HANDLER_SYMBOL(DlgjkPosedSignedF32, posed_signed<ffi::F32>,
                              bind_signed<ffi::F32>());
XLA_FFI_DEFINE_HANDLER_SYMBOL(DlgjkPosedSignedF64, posed_signed<ffi::F64>,
                              bind_signed<ffi::F64>());

// A Python module only so that setuptools builds, installs and finds the library
// like any extension (`dlgjk_jax._src.geometry._gjk_native`); the handlers are read from
// it with ctypes. KERNEL_VERSION changes whenever the FFI signature does, so a stale
// build is refused rather than called with the wrong operands.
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
  if (module != nullptr && PyModule_AddIntConstant(module, "KERNEL_VERSION", 8) < 0) {
    Py_DECREF(module);
    return nullptr;
  }
  return module;
}
