// Direct entries (plain C functions, called with ctypes) for one state at a time: the
// real-time guard's exact step without JAX's dispatch. They run the same code as the
// custom calls: kinematics_math.h's `tree_frames` (link_poses.cc) for the colliders'
// poses, then grouped_math.h's `StateCheck` in check mode (grouped_check.cc) for the
// verdict. dlgjk_jax.checking.state_check is their Python side; its tests hold them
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
// cannot be allocated). No global state: the call allocates its own scratch and may
// run on any thread. It cannot check buffer lengths: the Python side
// (checking/state_check.py) checks every table's shape against the sizes it passes.
#include <cstdint>
#include <memory>
#include <vector>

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
                   double free_tolerance) {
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
  std::vector<T> distance(n_groups), lower(n_groups);
  std::unique_ptr<bool[]> collide(new bool[n_groups]()), converged(new bool[n_groups]());
  state.verdicts(pose, owner, check, distance.data(), lower.data(), collide.get(),
                 converged.get());
  for (int64_t g = 0; g < n_groups; ++g) {
    if (collide[g]) return 1;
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
