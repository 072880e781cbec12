// XLA FFI lowering (CPU) of dlgjk_jax._src.geometry.posed_signed: signed distances
// between posed colliders (GJK, then EPA where GJK does not certify them apart), with
// targets "dlgjk_posed_signed_f32" / "_f64" (handler symbols DlgjkPosedSignedF32,
// DlgjkPosedSignedF64). The operands, threads and rules are gjk_posed.cc's; the maths
// of one query is epa_math.h. Its Python module is gjk_posed.cc's.
#include <cstdint>

#include "epa_math.h"
#include "ffi_batch.h"
#include "gjk_math.h"
#include "posed_query.h"
#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;

namespace {

using dlgjk::PosedOperands;
using dlgjk::Query;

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
  // The polytope's scratch grows with epa_iterations and horizon; it is allocated on
  // each worker thread, where a failed allocation could not be reported.
  if (iterations < 1 || epa_iterations < 1 || epa_iterations > dlgjk::kMaxIterations ||
      horizon < 3 || horizon > dlgjk::kMaxHorizon) {
    return ffi::Error::InvalidArgument(
        "posed_signed: iterations must be >= 1, epa_iterations in [1, 65536], horizon in "
        "[3, 4096]");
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
      dlgjk::write_face<DT>(q, res, ia, ib, lam);
    };
  };
  const PosedOperands<DT> in{table, col_a, rot_a, trans_a, col_b, rot_b, trans_b, need,
                             pose_a, pose_b};
  return dlgjk::each_query<DT>(
      "posed_signed", in, signed_distance->dimensions(),
      {{"lower_bound", lower_bound->dimensions()},
       {"converged", converged->dimensions()}},
      {{"ia", ia->dimensions()}, {"ib", ib->dimensions()}, {"lam", lam->dimensions()}},
      make_worker);
}

template <ffi::DataType DT>
auto bind_signed() {
  return dlgjk::bind_operands<DT>()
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

#define DLGJK_EXPORT extern "C" __attribute__((visibility("default")))
DLGJK_EXPORT XLA_FFI_Error* DlgjkPosedSignedF32(XLA_FFI_CallFrame* call_frame);
DLGJK_EXPORT XLA_FFI_Error* DlgjkPosedSignedF64(XLA_FFI_CallFrame* call_frame);

XLA_FFI_DEFINE_HANDLER_SYMBOL(DlgjkPosedSignedF32, posed_signed<ffi::F32>,
                              bind_signed<ffi::F32>());
XLA_FFI_DEFINE_HANDLER_SYMBOL(DlgjkPosedSignedF64, posed_signed<ffi::F64>,
                              bind_signed<ffi::F64>());
