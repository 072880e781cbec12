// DLNet's arithmetic for a block of states, shared by the custom call of
// dlnet_logits.cc and the guard's direct entry (direct.cc): a fully connected ReLU
// network with one output, per state
//   a = x;  z_j = bias_j + sum_i kernel_ij a_i (i in order);  a = max(z, 0) between
//   layers (NaN stays NaN: z < 0 is false for it),
// with the states of a block side by side in vector lanes, so that every state sees
// the operations of the scalar loop. Parameters per layer: kernel (n x m, row-major,
// as Flax stores it), then bias (m).
#ifndef DLGJK_JAX_GEOMETRY_NATIVE_DLNET_MATH_H_
#define DLGJK_JAX_GEOMETRY_NATIVE_DLNET_MATH_H_

#include <algorithm>
#include <cstdint>
#include <string>
#include <utility>

namespace dlgjk {
namespace dlnet {

constexpr int kMaxWidth = 256;  // widest layer
constexpr int kVectors = 2;     // vectors of states per block (8 states, 16 with AVX)
constexpr int kOutputs = 4;     // outputs accumulated together (kVectors * kOutputs
                                // accumulators stay in registers)

// GCC/Clang vector types: 4 and 8 floats; arithmetic on them is lane by lane, in the
// same IEEE operations as the scalar loop (-ffp-contract=off: no fused multiply-add).
typedef float Vec4 __attribute__((vector_size(16)));
typedef float Vec8 __attribute__((vector_size(32)));

// One layer for a block of states: z_j = bias_j + sum_i kernel_ij a_i (i in order),
// then max(z, 0) if `relu`. a: n x kVectors vectors, z: m x kVectors vectors.
template <typename V>
__attribute__((always_inline)) inline void block_layer(const float* kernel, const float* bias,
                                                       int n, int m, const V* a, V* z,
                                                       bool relu) {
  const V zero = {};
  for (int j0 = 0; j0 < m; j0 += kOutputs) {
    const int outputs = std::min(kOutputs, m - j0);
    V acc[kOutputs][kVectors];
    for (int r = 0; r < kOutputs; ++r) {
      for (int v = 0; v < kVectors; ++v) acc[r][v] = zero + bias[j0 + std::min(r, outputs - 1)];
    }
    for (int i = 0; i < n; ++i) {
      const float* w = kernel + static_cast<int64_t>(i) * m + j0;
      for (int r = 0; r < kOutputs; ++r) {
        const float wr = w[std::min(r, outputs - 1)];
        for (int v = 0; v < kVectors; ++v) acc[r][v] += wr * a[i * kVectors + v];
      }
    }
    for (int r = 0; r < outputs; ++r) {
      for (int v = 0; v < kVectors; ++v) {
        const V x = acc[r][v];
        z[(j0 + r) * kVectors + v] = relu ? (x < zero ? zero : x) : x;  // NaN stays NaN
      }
    }
  }
}

// Logits of `count` <= kVectors * lanes-per-vector states whose inputs start at
// x_base + x_offset[s]; unused lanes compute on zeros and are dropped.
template <typename V>
__attribute__((always_inline)) inline void block_logits(const float* x_base,
                                                        const int64_t* x_offset, int count,
                                                        const float* params,
                                                        const int32_t* widths, int n_widths,
                                                        float* out) {
  constexpr int kLanes = static_cast<int>(sizeof(V) / sizeof(float));
  alignas(64) V buf_a[kMaxWidth * kVectors];
  alignas(64) V buf_b[kMaxWidth * kVectors];
  V* a = buf_a;
  V* z = buf_b;
  for (int i = 0; i < widths[0]; ++i) {
    for (int v = 0; v < kVectors; ++v) {
      for (int l = 0; l < kLanes; ++l) {
        const int s = v * kLanes + l;
        a[i * kVectors + v][l] = s < count ? x_base[x_offset[s] + i] : 0.0f;
      }
    }
  }
  const float* p = params;
  const int n_layers = n_widths - 1;
  for (int l = 0; l < n_layers; ++l) {
    const int n = widths[l], m = widths[l + 1];
    block_layer<V>(p, p + static_cast<int64_t>(n) * m, n, m, a, z, l + 1 < n_layers);
    std::swap(a, z);
    p += static_cast<int64_t>(n) * m + m;
  }
  for (int s = 0; s < count; ++s) out[s] = a[s / kLanes][s % kLanes];
}

// Checks the layer widths against the operands; empty string when they fit.
inline std::string check_widths(const int32_t* widths, int64_t n_widths, int64_t n_in,
                                int64_t n_params) {
  if (n_widths < 2) return "widths needs at least two entries";
  if (widths[0] != n_in) return "widths[0] is not x's last dimension";
  if (widths[n_widths - 1] != 1) return "the last width is not 1 (one logit)";
  int64_t size = 0;
  for (int64_t l = 0; l < n_widths; ++l) {
    if (widths[l] < 1 || widths[l] > kMaxWidth) {
      return "width " + std::to_string(widths[l]) + " outside [1, " + std::to_string(kMaxWidth) +
             "]";
    }
    if (l > 0) size += static_cast<int64_t>(widths[l - 1]) * widths[l] + widths[l];
  }
  if (size != n_params) {
    return "params has " + std::to_string(n_params) + " values, the widths need " +
           std::to_string(size);
  }
  return "";
}

}  // namespace dlnet
}  // namespace dlgjk

#endif  // DLGJK_JAX_GEOMETRY_NATIVE_DLNET_MATH_H_
