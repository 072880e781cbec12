// XLA FFI lowering (CPU) of dlgjk_jax._src.robots.kinematics.link_poses: the poses of
// chosen links of a kinematic tree at one configuration.
//
// The JAX function `link_poses` (dlgjk_jax/_src/robots/kinematics.py, whose maths is
// `link_frames`) is the contract; this file is its CPU lowering, called through
// `jax.ffi.ffi_call` with targets "dlgjk_link_poses_f32" / "dlgjk_link_poses_f64"
// (handler symbols DlgjkLinkPosesF32, DlgjkLinkPosesF64). The tree knows no robot
// file: its links come as tables, parents before children.
//
// Operands (B... = batch axes that `jax.vmap` adds with vmap_method="expand_dims":
// each operand's batch axis has either the full size or 1, which broadcasts):
//   q          (B..., J) T       joint values, metres or radians
//   links      (B..., L, 4) int32  per link: parent (< its own index, -1 for a root),
//                                joint (in [0, J), -1 for a fixed link), prismatic (0/1),
//                                flags (bit 0: compose the origin, bit 1: a post transform)
//   transforms (B..., L, 2, 3, 4) T  per link: origin and post, the top 3 rows of
//                                their 4 x 4 matrices (a root's origin already moved by
//                                -shift, in float64 before the cast)
//   motion     (B..., L, 14) T   per link: unit axis (3), scale, offset (joint value =
//                                scale * q[joint] + offset), and K^2 (3 x 3, K the
//                                axis' cross-product matrix, squared in float64 before
//                                the cast, as link_frames has it)
//   wanted     (B..., W) int32   the links whose poses are returned, in [0, L)
// Results: rot (B..., W, 3, 3) T, trans (B..., W, 3) T: world = rot @ p + trans.
//
// Per link, as link_frames: frame = parent frame (a root: its origin), composed with
// the origin where flags bit 0 is set (not for a root), then with the joint's motion
// (a rotation I + sin(v) K + (1 - cos(v)) K^2 about the axis, Rodrigues' formula, or a
// translation v axis) and its post, or with the post alone for a fixed link. Products
// of 3 x 4 affine transforms sum over k in order (the bottom row 0 0 0 1 implied), in
// T, without FMA contraction: results agree with XLA's to rounding, not bit for bit.
// Malformed tables (a parent not before its child, a joint or wanted index out of
// range) are refused with an error before any work.
//
// Threads: the states are shared, in chunks of kChunk, by dlgjk::thread_count threads.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "ffi_batch.h"
#include "kinematics_math.h"
#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;

namespace {

constexpr int64_t kChunk = 64;  // states per unit of work

template <ffi::DataType DT>
ffi::Error link_poses(ffi::Buffer<DT> q, ffi::Buffer<ffi::S32> links, ffi::Buffer<DT> transforms,
                      ffi::Buffer<DT> motion, ffi::Buffer<ffi::S32> wanted,
                      ffi::ResultBuffer<DT> rot, ffi::ResultBuffer<DT> trans) {
  using T = ffi::NativeType<DT>;
  const char* who = "link_poses";
  auto out_dims = trans->dimensions();
  if (out_dims.size() < 2) return ffi::Error::InvalidArgument("link_poses: trans rank < 2");
  const std::vector<int64_t> batch(out_dims.begin(), out_dims.end() - 2);
  const int64_t n_wanted = out_dims[out_dims.size() - 2];
  dlgjk::Batched q_op, links_op, tf_op, motion_op, wanted_op, unused;
  std::vector<int64_t> q_dims, link_dims;
  ffi::Error err = dlgjk::batch_strides(who, "q", q.dimensions(), batch, {-2}, &q_op, &q_dims);
  if (err.failure()) return err;
  err = dlgjk::batch_strides(who, "links", links.dimensions(), batch, {-2, 4}, &links_op,
                             &link_dims);
  if (err.failure()) return err;
  const int64_t n_joints = q_dims[0], n_links = link_dims[0];
  err = dlgjk::check_operands(who, batch, {
      {"transforms", transforms.dimensions(), {n_links, 2, 3, 4}, &tf_op},
      {"motion", motion.dimensions(), {n_links, 14}, &motion_op},
      {"wanted", wanted.dimensions(), {n_wanted}, &wanted_op},
      {"rot", rot->dimensions(), {n_wanted, 3, 3}, &unused},
  });
  if (err.failure()) return err;
  const int32_t* lk = links.typed_data();
  for (size_t r = 0; r < links.element_count() / 4; ++r) {
    const int64_t own = static_cast<int64_t>(r) % n_links;
    const int32_t parent = lk[4 * r], joint = lk[4 * r + 1];
    if (parent < -1 || parent >= own || joint < -1 || joint >= n_joints) {
      return ffi::Error::InvalidArgument("link_poses: link " + std::to_string(own) +
                                         " has parent " + std::to_string(parent) +
                                         " or joint " + std::to_string(joint) + " out of range");
    }
  }
  for (size_t r = 0; r < wanted.element_count(); ++r) {
    const int32_t w = wanted.typed_data()[r];
    if (w < 0 || w >= n_links) {
      return ffi::Error::InvalidArgument("link_poses: wanted link " + std::to_string(w) +
                                         " outside [0, " + std::to_string(n_links) + ")");
    }
  }
  int64_t n_batch = 1;
  for (int64_t d : batch) n_batch *= d;
  if (n_batch * n_wanted == 0) return ffi::Error::Success();

  std::atomic<int64_t> next_chunk{0};
  auto work = [&]() {
    std::vector<T> frames(12 * n_links);
    for (;;) {
      const int64_t lo = kChunk * next_chunk.fetch_add(1, std::memory_order_relaxed);
      if (lo >= n_batch) return;
      const int64_t hi = std::min(n_batch, lo + kChunk);
      for (int64_t b = lo; b < hi; ++b) {
        const T* qb = q.typed_data() + dlgjk::offset(q_op, batch, b);
        const int32_t* lb = links.typed_data() + dlgjk::offset(links_op, batch, b);
        const T* tb = transforms.typed_data() + dlgjk::offset(tf_op, batch, b);
        const T* mb = motion.typed_data() + dlgjk::offset(motion_op, batch, b);
        dlgjk::tree_frames(qb, lb, tb, mb, n_links, frames.data());
        const int32_t* wb = wanted.typed_data() + dlgjk::offset(wanted_op, batch, b);
        T* rb = rot->typed_data() + b * n_wanted * 9;
        T* trb = trans->typed_data() + b * n_wanted * 3;
        for (int64_t w = 0; w < n_wanted; ++w) {
          const T* f = frames.data() + 12 * wb[w];
          for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) rb[9 * w + 3 * i + j] = f[4 * i + j];
            trb[3 * w + i] = f[4 * i + 3];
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
      .template Arg<ffi::Buffer<DT>>()        // q
      .template Arg<ffi::Buffer<ffi::S32>>()  // links
      .template Arg<ffi::Buffer<DT>>()        // transforms
      .template Arg<ffi::Buffer<DT>>()        // motion
      .template Arg<ffi::Buffer<ffi::S32>>()  // wanted
      .template Ret<ffi::Buffer<DT>>()        // rot
      .template Ret<ffi::Buffer<DT>>();       // trans
}

}  // namespace

#define DLGJK_EXPORT extern "C" __attribute__((visibility("default")))
DLGJK_EXPORT XLA_FFI_Error* DlgjkLinkPosesF32(XLA_FFI_CallFrame* call_frame);
DLGJK_EXPORT XLA_FFI_Error* DlgjkLinkPosesF64(XLA_FFI_CallFrame* call_frame);

XLA_FFI_DEFINE_HANDLER_SYMBOL(DlgjkLinkPosesF32, link_poses<ffi::F32>, bind<ffi::F32>());
XLA_FFI_DEFINE_HANDLER_SYMBOL(DlgjkLinkPosesF64, link_poses<ffi::F64>, bind<ffi::F64>());
