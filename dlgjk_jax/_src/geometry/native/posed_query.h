// The query loop shared by the handlers of gjk_posed.cc and posed_signed.cc: their
// common operands (a hull table, collider and pose indices, pose tables, `need`),
// checked against the batch shape that `jax.vmap` adds, and every query handed to a
// per-thread worker (the threads and chunks of ffi_batch.h). See gjk_posed.cc for the
// operands' shapes and the rules for skipped and invalid queries.
#ifndef DLGJK_JAX_GEOMETRY_NATIVE_POSED_QUERY_H_
#define DLGJK_JAX_GEOMETRY_NATIVE_POSED_QUERY_H_

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <initializer_list>
#include <string>
#include <utility>
#include <vector>

#include "ffi_batch.h"
#include "gjk_math.h"
#include "xla/ffi/api/ffi.h"

namespace dlgjk {

namespace ffi = xla::ffi;

constexpr int64_t kChunk = 64;  // queries per unit of work (and per thread, at least)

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

// Writes query q's face (`posed.face_results`): 4 vertex indices into A and into B and
// their 4 weights, from a result with arrays ia, ib and lam.
template <ffi::DataType DT, typename Result>
inline void write_face(int64_t q, const Result& res, ffi::ResultBuffer<ffi::S32>& ia,
                       ffi::ResultBuffer<ffi::S32>& ib, ffi::ResultBuffer<DT>& lam) {
  for (int k = 0; k < 4; ++k) {
    ia->typed_data()[4 * q + k] = res.ia[k];
    ib->typed_data()[4 * q + k] = res.ib[k];
    lam->typed_data()[4 * q + k] = res.lam[k];
  }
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

}  // namespace dlgjk

#endif  // DLGJK_JAX_GEOMETRY_NATIVE_POSED_QUERY_H_
