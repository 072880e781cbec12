// Direct entries (plain C functions, called with ctypes) for one state at a time: the
// real-time guard's exact step without JAX's dispatch. They run the same code as the
// custom calls: kinematics_math.h's `tree_frames` (link_poses.cc) for the colliders'
// poses, then grouped_math.h's `StateCheck` in check mode (grouped_check.cc) for the
// verdict. dlgjk_jax._src.checking.state_check is their Python side; its tests hold them
// equal to the custom calls.
//
// int DlgjkStateCollidesF32 / F64(
//     q (J,), J,
//     links (L, 4) int32, transforms (L, 2, 3, 4), motion (L, 14), L,
//     collider_links (C,) int32: each collider's link,
//     table (C, V, 3), C, V, center (C, 3), radius (C,), segment (C, 2, 3),
//     capsule_radius (C,),
//     col_a, col_b, owner (K,) int32, K, check (G,) bool, G,
//     iterations, tolerance_eps, relative_gap_eps, margin_eps, free_tolerance)
// (the operands and attributes of link_poses.cc and grouped_check.cc, one state,
// C-contiguous buffers) returns 1 where some checked group collides (or cannot be
// certified), 0 where every checked group is certified free, and -1, before any
// work, for malformed tables: a size < 1 where one is needed, a parent not before its
// child, or a joint, link, collider or group index out of range (and -1 if its scratch
// cannot be allocated). DlgjkPairVerdictsF32 (below) gives each collider pair's own
// verdict instead. No global state: the call allocates its own scratch and may
// run on any thread. It cannot check buffer lengths: the Python side
// (checking/state_check.py) checks every table's shape against the sizes it passes.
#include <cmath>
#include <cstdint>
#include <memory>
#include <vector>

#include "dlnet_math.h"
#include "grouped_math.h"
#include "kinematics_math.h"

namespace {

bool in_range(const int32_t* v, int64_t n, int64_t lo, int64_t hi) {
  for (int64_t i = 0; i < n; ++i) {
    if (v[i] < lo || v[i] >= hi) return false;
  }
  return true;
}

bool tree_ok(const int32_t* links, int64_t n_links, int64_t n_joints) {
  for (int64_t i = 0; i < n_links; ++i) {
    if (links[4 * i] < -1 || links[4 * i] >= i) return false;
    if (links[4 * i + 1] < -1 || links[4 * i + 1] >= n_joints) return false;
  }
  return true;
}

template <typename T>
int state_collides(const T* q, int64_t n_joints, const int32_t* links, const T* transforms,
                   const T* motion, int64_t n_links, const int32_t* collider_links,
                   const T* table, int64_t n_col, int64_t n_vert, const T* center,
                   const T* radius, const T* segment, const T* capsule_radius,
                   const int32_t* col_a, const int32_t* col_b, const int32_t* owner,
                   int64_t n_pairs, const bool* check, int64_t n_groups, int64_t iterations,
                   double tolerance_eps, double relative_gap_eps, double margin_eps,
                   double free_tolerance, bool* pair_collide = nullptr) {
  if (n_links < 1 || n_col < 1 || n_vert < 1 || n_pairs < 0 || n_groups < 1 || iterations < 1 ||
      !tree_ok(links, n_links, n_joints) || !in_range(collider_links, n_col, 0, n_links) ||
      !in_range(col_a, n_pairs, 0, n_col) || !in_range(col_b, n_pairs, 0, n_col) ||
      !in_range(owner, n_pairs, 0, n_groups)) {
    return -1;
  }
  std::vector<T> frames(12 * n_links), rot(9 * n_col), trans(3 * n_col);
  dlgjk::tree_frames(q, links, transforms, motion, n_links, frames.data());
  for (int64_t c = 0; c < n_col; ++c) {
    const T* f = frames.data() + 12 * collider_links[c];
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) rot[9 * c + 3 * i + j] = f[4 * i + j];
      trans[3 * c + i] = f[4 * i + 3];
    }
  }
  const dlgjk::HullTable<T> hulls(table, 1, n_col, n_vert);
  const dlgjk::Rules<T> rules{iterations, static_cast<T>(tolerance_eps),
                              static_cast<T>(relative_gap_eps), true,
                              static_cast<T>(free_tolerance)};
  dlgjk::StateCheck<T> state(hulls, rules, n_col, n_pairs, n_groups, margin_eps,
                             static_cast<T>(free_tolerance));
  const typename dlgjk::StateCheck<T>::Pose pose{0, rot.data(), trans.data(), col_a, col_b};
  state.bounds(pose, dlgjk::bounds::Shapes<T>{center, radius, segment, capsule_radius});
  if (pair_collide != nullptr) {  // per collider pair: no groups, no stop
    state.pair_verdicts(pose, pair_collide);
    for (int64_t p = 0; p < n_pairs; ++p) {
      if (pair_collide[p]) return 1;
    }
    return 0;
  }
  std::vector<T> distance(n_groups), lower(n_groups);
  std::unique_ptr<bool[]> collide(new bool[n_groups]()), converged(new bool[n_groups]());
  state.verdicts(pose, owner, check, distance.data(), lower.data(), collide.get(),
                 converged.get());
  for (int64_t g = 0; g < n_groups; ++g) {
    if (collide[g]) return 1;
  }
  return 0;
}

// The guard's first level for one float32 state (learning/guard.py's _BlockNetwork,
// Algorithm 1 steps 2-4), per arm pair p:
//   reduced = [q[la] - q[lb], q[sa], q[sb]]          (joints row p: la, sa, lb, sb)
//   snapped = lower + clip(round_half_even((reduced - lower) / step), 0, top) * step
//   x = ((rounded[p] ? snapped : reduced) - center) / half   (grid row p: lower, step,
//                                                             top, center, half)
//   risk[p] = !(logit(x) > logit_k[p])                (NaN is at risk)
// in float32, each operation rounded once (no FMA), DLNet by dlnet_math.h. Returns 0,
// or -1 before any work for malformed tables (a joint index out of range, widths that
// do not fit, parameters outside the buffer, a grid value that is not finite, a step
// or half range that is not > 0).
int first_level(const float* q, int64_t n_joints, const int32_t* joints, const float* grid,
                const bool* rounded, const float* params, int64_t n_params,
                const int64_t* param_offset, const int32_t* widths, int64_t n_widths,
                const double* logit_k, int64_t n_pairs, bool* risk) {
  if (n_pairs < 1 || n_widths < 2 || n_widths > 64 || !in_range(joints, 4 * n_pairs, 0, n_joints)) {
    return -1;
  }
  for (int64_t p = 0; p < n_pairs; ++p) {
    const int32_t* w = widths + p * n_widths;
    int64_t size = 0;
    for (int64_t l = 1; l < n_widths; ++l) size += int64_t{w[l - 1]} * w[l] + w[l];
    const float* g = grid + 15 * p;
    bool axes_ok = true;
    for (int k = 0; k < 15; ++k) axes_ok = axes_ok && std::isfinite(g[k]);
    for (int k = 0; k < 3; ++k) axes_ok = axes_ok && g[3 + k] > 0 && g[6 + k] >= 0 && g[12 + k] > 0;
    if (!dlgjk::dlnet::check_widths(w, n_widths, 3, size).empty() || param_offset[p] < 0 ||
        param_offset[p] > n_params - size || !axes_ok) {
      return -1;
    }
  }
  for (int64_t p = 0; p < n_pairs; ++p) {
    const int32_t* j = joints + 4 * p;
    const float* g = grid + 15 * p;  // lower, step, top, center, half: 3 values each
    const float reduced[3] = {q[j[0]] - q[j[2]], q[j[1]], q[j[3]]};
    float x[3];
    for (int k = 0; k < 3; ++k) {
      const float index = std::nearbyint((reduced[k] - g[k]) / g[3 + k]);  // half to even
      const float clipped = std::min(std::max(index, 0.0f), g[6 + k]);    // NaN stays NaN
      const float value = rounded[p] ? g[k] + clipped * g[3 + k] : reduced[k];
      x[k] = (value - g[9 + k]) / g[12 + k];
    }
    const int64_t x_offset[1] = {0};
    float logit;
    dlgjk::dlnet::block_logits<dlgjk::dlnet::Vec4>(x, x_offset, 1, params + param_offset[p],
                                                   widths + p * n_widths,
                                                   static_cast<int>(n_widths), &logit);
    risk[p] = !(static_cast<double>(logit) > logit_k[p]);
  }
  return 0;
}

}  // namespace

#define DLGJK_EXPORT extern "C" __attribute__((visibility("default")))
#define DLGJK_DIRECT(NAME, T)                                                                   \
  DLGJK_EXPORT int NAME(const T* q, int64_t n_joints, const int32_t* links,                    \
                        const T* transforms, const T* motion, int64_t n_links,                 \
                        const int32_t* collider_links, const T* table, int64_t n_col,          \
                        int64_t n_vert, const T* center, const T* radius, const T* segment,    \
                        const T* capsule_radius, const int32_t* col_a, const int32_t* col_b,   \
                        const int32_t* owner, int64_t n_pairs, const bool* check,              \
                        int64_t n_groups, int64_t iterations, double tolerance_eps,            \
                        double relative_gap_eps, double margin_eps, double free_tolerance) {   \
    try {                                                                                       \
      return state_collides<T>(q, n_joints, links, transforms, motion, n_links,                \
                               collider_links, table, n_col, n_vert, center, radius, segment,  \
                               capsule_radius, col_a, col_b, owner, n_pairs, check, n_groups,  \
                               iterations, tolerance_eps, relative_gap_eps, margin_eps,        \
                               free_tolerance);                                                \
    } catch (...) { /* out of memory: no C++ exception crosses the C boundary */              \
      return -1;                                                                                \
    }                                                                                           \
  }

DLGJK_DIRECT(DlgjkStateCollidesF32, float)
DLGJK_DIRECT(DlgjkStateCollidesF64, double)

// int DlgjkPairVerdictsF32(the arguments of DlgjkStateCollidesF32 but check and G,
//     collide (K,) bool, written)
// Each collider pair's own check-mode verdict for one state (no groups, no stop at
// the first colliding one): collide[p] is true where pair p collides or cannot be
// certified free. Returns 1 where some pair does, 0 where none does, -1 for malformed
// tables (as DlgjkStateCollidesF32).
DLGJK_EXPORT int DlgjkPairVerdictsF32(
    const float* q, int64_t n_joints, const int32_t* links, const float* transforms,
    const float* motion, int64_t n_links, const int32_t* collider_links, const float* table,
    int64_t n_col, int64_t n_vert, const float* center, const float* radius,
    const float* segment, const float* capsule_radius, const int32_t* col_a,
    const int32_t* col_b, const int32_t* owner, int64_t n_pairs, int64_t iterations,
    double tolerance_eps, double relative_gap_eps, double margin_eps, double free_tolerance,
    bool* collide) {
  try {
    const bool check[1] = {true};
    return state_collides<float>(q, n_joints, links, transforms, motion, n_links,
                                 collider_links, table, n_col, n_vert, center, radius, segment,
                                 capsule_radius, col_a, col_b, owner, n_pairs, check, 1,
                                 iterations, tolerance_eps, relative_gap_eps, margin_eps,
                                 free_tolerance, collide);
  } catch (...) {  // out of memory: no C++ exception crosses the C boundary
    return -1;
  }
}

// int DlgjkFirstLevelF32(q (J,), J, joints (P, 4) int32, grid (P, 5, 3), rounded (P,) bool,
//     params (N,), N, param_offset (P,) int64, widths (P, W) int32, W, logit_k (P,)
//     float64, P, risk (P,) bool, written)
// `first_level` above: 0, or -1 for malformed tables.
DLGJK_EXPORT int DlgjkFirstLevelF32(const float* q, int64_t n_joints, const int32_t* joints,
                                    const float* grid, const bool* rounded, const float* params,
                                    int64_t n_params, const int64_t* param_offset,
                                    const int32_t* widths, int64_t n_widths,
                                    const double* logit_k, int64_t n_pairs, bool* risk) {
  return first_level(q, n_joints, joints, grid, rounded, params, n_params, param_offset, widths,
                     n_widths, logit_k, n_pairs, risk);
}

// bool outside(q, lower, upper, J): some value is NaN, infinite or outside [lower, upper]
// (limits/invalid_values' rule; comparisons are exact in double for values and limits
// of any narrower float type).
template <typename T>
bool outside(const T* q, const T* lower, const T* upper, int64_t n_joints) {
  for (int64_t j = 0; j < n_joints; ++j) {
    if (!std::isfinite(q[j]) || q[j] < lower[j] || q[j] > upper[j]) return true;
  }
  return false;
}

// int DlgjkGuardStepF32(
//     q (J,) float64, J, lower, upper (J,) float64: q's limits in q's own dtype, widened
//     to float64 (limits.checked_limits), lower32, upper32 (J,) float32: the float32
//     limits,
//     then the arguments of DlgjkFirstLevelF32 after J but risk, then those of
//     DlgjkStateCollidesF32 after J but check and G, with n_always after K: the groups
//     are the P pairs of the first level, then n_always groups without one (a scene's
//     pairs), at risk in every command)
// One guard command in one call (learning/guard.py, Guard.allow): the limit check of
// q as given, the cast to float32 (round to nearest), the first level, and, for the
// pairs at risk, the exact step with guard_exact's float32 limit check. Returns
//   0  no pair at risk: allowed;
//   1  pairs at risk, all certified free, the float32 state within limits: allowed;
//   2  a pair collides or is not certified, or the float32 state is outside: refused;
//   3  q itself is NaN, infinite or outside its limits (the caller says which);
//  -1  malformed tables, before any work.
DLGJK_EXPORT int DlgjkGuardStepF32(
    const double* q, int64_t n_joints, const double* lower, const double* upper,
    const float* lower32, const float* upper32, const int32_t* joints, const float* grid,
    const bool* rounded, const float* params, int64_t n_params, const int64_t* param_offset,
    const int32_t* widths, int64_t n_widths, const double* logit_k, int64_t n_pairs,
    const int32_t* links, const float* transforms, const float* motion, int64_t n_links,
    const int32_t* collider_links, const float* table, int64_t n_col, int64_t n_vert,
    const float* center, const float* radius, const float* segment,
    const float* capsule_radius, const int32_t* col_a, const int32_t* col_b,
    const int32_t* owner, int64_t n_collider_pairs, int64_t n_always, int64_t iterations,
    double tolerance_eps, double relative_gap_eps, double margin_eps, double free_tolerance) {
  try {
    if (n_joints < 1 || n_pairs < 1 || n_always < 0) return -1;
    if (outside(q, lower, upper, n_joints)) return 3;
    std::vector<float> q32(q, q + n_joints);  // float32, rounded to nearest
    const int64_t n_groups = n_pairs + n_always;  // groups without a first level: at risk
    std::unique_ptr<bool[]> risk(new bool[n_groups]());
    if (first_level(q32.data(), n_joints, joints, grid, rounded, params, n_params, param_offset,
                    widths, n_widths, logit_k, n_pairs, risk.get()) < 0) {
      return -1;
    }
    for (int64_t g = n_pairs; g < n_groups; ++g) risk[g] = true;
    bool any = false;
    for (int64_t g = 0; g < n_groups; ++g) any = any || risk[g];
    if (!any) return 0;
    const int out = state_collides<float>(
        q32.data(), n_joints, links, transforms, motion, n_links, collider_links, table, n_col,
        n_vert, center, radius, segment, capsule_radius, col_a, col_b, owner, n_collider_pairs,
        risk.get(), n_groups, iterations, tolerance_eps, relative_gap_eps, margin_eps,
        free_tolerance);
    if (out < 0) return -1;
    return out == 1 || outside(q32.data(), lower32, upper32, n_joints) ? 2 : 1;
  } catch (...) {  // out of memory: no C++ exception crosses the C boundary
    return -1;
  }
}
