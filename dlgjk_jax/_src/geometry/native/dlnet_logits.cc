// XLA FFI lowering (CPU) of dlgjk_jax._src.learning.dlnet.logit_free: DLNet's logit, a
// fully connected ReLU network with one output, for a batch of normalised inputs.
//
// The JAX function `logit_free` (dlgjk_jax/_src/learning/dlnet.py, Flax's nn.Dense layers)
// is the contract; this file is its CPU lowering, called through `jax.ffi.ffi_call`
// with target "dlgjk_dlnet_logits_f32" (handler symbol DlgjkDlnetLogitsF32).
//
// Operands (B... = batch axes; `jax.vmap` adds them with vmap_method="expand_dims",
// and each operand's batch axis has either the full size or 1, which broadcasts):
//   x       (B..., n_in) f32   normalised inputs
//   params  (B..., P) f32      per layer l: kernel (w_l x w_{l+1}, row-major, as Flax
//                              stores it) then bias (w_{l+1}); P = sum of both sizes
//   widths  (B..., L + 1) s32  w_0 = n_in, the hidden widths, w_L = 1; at most
//                              kMaxWidth each; the same for every batch element
// Result: logits (B...) f32.
//
// Per state: a = x; per layer z_j = bias_j + sum_i kernel_ij a_i, summed over i in
// order, and a = max(z, 0) between layers (NaN stays NaN: the comparison z < 0 is
// false for it). The states are processed kLanes at a time so that the compiler
// vectorises across states; every state sees the same operations as the scalar loop.
// The order differs from XLA's batched dots, so logits agree with the JAX kernel to
// float32 rounding, not bit for bit: `dlgjk_jax._src.learning.threshold` proves the bound
// on that difference for any order, and every shipped threshold covers it.
//
// SIMD: 4-float vectors (SSE, the build's baseline) or, chosen at run time where the
// CPU has it, 8-float AVX vectors; DLGJK_SIMD=sse keeps the baseline.
//
// Malformed operands (a rank or width that does not match, P not the sum of the layer
// sizes, a width outside [1, kMaxWidth], batched widths) are refused with an error
// before any work. Threads: states in chunks of kChunk, shared by
// dlgjk::thread_count threads.
#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <vector>

#include "dlnet_math.h"
#include "ffi_batch.h"
#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;

namespace {

constexpr int64_t kChunk = 4096;  // states per unit of work
using dlgjk::dlnet::kVectors;
using dlgjk::dlnet::Vec4;
using dlgjk::dlnet::Vec8;
typedef void (*BlockFn)(const float*, const int64_t*, int, const float*, const int32_t*, int,
                        float*);

void block_logits_4(const float* x, const int64_t* off, int count, const float* params,
                    const int32_t* widths, int n_widths, float* out) {
  dlgjk::dlnet::block_logits<Vec4>(x, off, count, params, widths, n_widths, out);
}

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
// The same kernel on 8-float AVX vectors, chosen at run time where the CPU has AVX
// (the build's baseline is SSE4.2: -march=x86-64-v2).
__attribute__((target("avx"))) void block_logits_8(const float* x, const int64_t* off,
                                                    int count, const float* params,
                                                    const int32_t* widths, int n_widths,
                                                    float* out) {
  dlgjk::dlnet::block_logits<Vec8>(x, off, count, params, widths, n_widths, out);
}

// DLGJK_SIMD=sse (read at each call) keeps the 4-float kernel, so that tests can
// compare the two: they must agree bit for bit, lane by lane.
BlockFn pick_block() {
  const char* simd = std::getenv("DLGJK_SIMD");
  const bool baseline = simd != nullptr && std::string(simd) == "sse";
  return !baseline && __builtin_cpu_supports("avx") ? block_logits_8 : block_logits_4;
}
constexpr int kMaxLanes = 8 * kVectors;
#else
BlockFn pick_block() { return block_logits_4; }
constexpr int kMaxLanes = 4 * kVectors;
#endif

int block_lanes(BlockFn fn) { return fn == block_logits_4 ? 4 * kVectors : kMaxLanes; }

ffi::Error dlnet_logits(ffi::Buffer<ffi::F32> x, ffi::Buffer<ffi::F32> params,
                        ffi::Buffer<ffi::S32> widths, ffi::ResultBuffer<ffi::F32> logits) {
  const char* who = "dlnet_logits";
  auto out_dims = logits->dimensions();
  const std::vector<int64_t> batch(out_dims.begin(), out_dims.end());
  dlgjk::Batched x_op, params_op, widths_op;
  std::vector<int64_t> x_dims, p_dims, w_dims;
  ffi::Error err = dlgjk::batch_strides(who, "x", x.dimensions(), batch, {-1}, &x_op, &x_dims);
  if (err.failure()) return err;
  err = dlgjk::batch_strides(who, "params", params.dimensions(), batch, {-1}, &params_op, &p_dims);
  if (err.failure()) return err;
  err = dlgjk::batch_strides(who, "widths", widths.dimensions(), batch, {-1}, &widths_op, &w_dims);
  if (err.failure()) return err;
  for (int64_t stride : widths_op.stride) {
    if (stride != 0) return ffi::Error::InvalidArgument("dlnet_logits: widths is batched");
  }
  const std::vector<int32_t> width(widths.typed_data(), widths.typed_data() + w_dims[0]);
  const std::string bad =
      dlgjk::dlnet::check_widths(width.data(), static_cast<int64_t>(width.size()), x_dims[0],
                                 p_dims[0]);
  if (!bad.empty()) return ffi::Error::InvalidArgument(std::string(who) + ": " + bad);
  int64_t n_batch = 1;
  for (int64_t d : batch) n_batch *= d;
  if (n_batch == 0) return ffi::Error::Success();

  // The common layout, one network for every state and inputs stored densely, needs
  // no per-state offset arithmetic (integer divisions cost more than the network).
  bool shared = true, dense = true;
  int64_t expect = x_dims[0];
  for (size_t k = batch.size(); k-- > 0;) {
    shared = shared && params_op.stride[k] == 0;
    dense = dense && (batch[k] == 1 || x_op.stride[k] == expect);
    expect *= batch[k];
  }
  const BlockFn block = pick_block();
  const int lanes = block_lanes(block);
  std::atomic<int64_t> next_chunk{0};
  auto work = [&]() {
    int64_t x_offset[kMaxLanes];
    for (;;) {
      const int64_t lo = kChunk * next_chunk.fetch_add(1, std::memory_order_relaxed);
      if (lo >= n_batch) return;
      const int64_t hi = std::min(n_batch, lo + kChunk);
      for (int64_t b = lo; b < hi;) {
        // a block: up to kLanes consecutive states that share one set of parameters
        const int64_t p_off = shared ? 0 : dlgjk::offset(params_op, batch, b);
        int count = 0;
        while (count < lanes && b + count < hi &&
               (shared || dlgjk::offset(params_op, batch, b + count) == p_off)) {
          x_offset[count] = dense ? (b + count) * x_dims[0] : dlgjk::offset(x_op, batch, b + count);
          ++count;
        }
        block(x.typed_data(), x_offset, count, params.typed_data() + p_off, width.data(),
              static_cast<int>(width.size()), logits->typed_data() + b);
        b += count;
      }
    }
  };
  dlgjk::run_parallel(dlgjk::thread_count(n_batch, kChunk), work);
  return ffi::Error::Success();
}

}  // namespace

#define DLGJK_EXPORT extern "C" __attribute__((visibility("default")))
DLGJK_EXPORT XLA_FFI_Error* DlgjkDlnetLogitsF32(XLA_FFI_CallFrame* call_frame);

XLA_FFI_DEFINE_HANDLER_SYMBOL(DlgjkDlnetLogitsF32, dlnet_logits,
                              ffi::Ffi::Bind()
                                  .Arg<ffi::Buffer<ffi::F32>>()   // x
                                  .Arg<ffi::Buffer<ffi::F32>>()   // params
                                  .Arg<ffi::Buffer<ffi::S32>>()   // widths
                                  .Ret<ffi::Buffer<ffi::F32>>());  // logits
