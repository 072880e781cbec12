// The broadphase bounds of one state's collider pairs, shared by pair_bounds.cc and
// grouped_check.cc: a C++ lowering of dlgjk_jax/_src/geometry/pair_bounds.py's `_jax_bounds`
// (and capsule.lower_bound / capsule.segment_distance), operation for operation.
//
// For the C colliders of one state, with m the posed bounding-sphere centres and s
// the posed capsule segments, scale = max |m| + max radius, and for a pair (a, b):
//   upper = |m_a - m_b|
//   lower = max(upper - radius_a - radius_b,
//               |seg_a - seg_b| - cap_a - cap_b - margin_eps eps (|s_a| + |s_b| + scale))
// NaN in, NaN out (jnp.maximum and jnp.max propagate NaN). Plain float arithmetic in T,
// no FMA contraction (-ffp-contract=off): results agree with the pure-JAX reference to
// rounding, and the capsule bound's margin covers either rounding.
#ifndef DLGJK_JAX_GEOMETRY_NATIVE_BOUNDS_MATH_H_
#define DLGJK_JAX_GEOMETRY_NATIVE_BOUNDS_MATH_H_

#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "gjk_math.h"

namespace dlgjk {
namespace bounds {

template <typename T>
T clip01(T x) {  // jnp.clip(x, 0, 1): NaN stays NaN
  return x < T(0) ? T(0) : (x > T(1) ? T(1) : x);
}

template <typename T>
T norm3(const T* v) {
  return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
}

// pose_points for one point: sum over k of p[k] * rot[i, k], then + trans[i].
template <typename T>
void pose_point(const T* rot, const T* trans, const T* p, T* out) {
  for (int i = 0; i < 3; ++i) {
    out[i] = p[0] * rot[3 * i] + p[1] * rot[3 * i + 1] + p[2] * rot[3 * i + 2] + trans[i];
  }
}

// capsule.segment_distance: the distance of the segments [p0, p1] and [q0, q1].
template <typename T>
T segment_distance(const T* p0, const T* p1, const T* q0, const T* q1) {
  T d1[3], d2[3], r[3];
  for (int i = 0; i < 3; ++i) {
    d1[i] = p1[i] - p0[i];
    d2[i] = q1[i] - q0[i];
    r[i] = p0[i] - q0[i];
  }
  using internal::dot;
  using internal::nan_max;
  const T a = dot(d1, d1), e = dot(d2, d2), f = dot(d2, r);
  const T c = dot(d1, r), b = dot(d1, d2);
  const T tiny = std::numeric_limits<T>::min();
  const T safe_a = nan_max(a, tiny), safe_e = nan_max(e, tiny);
  const T denom = a * e - b * b;
  T s = denom > T(0) ? clip01((b * f - c * e) / nan_max(denom, tiny)) : T(0);
  T t = (b * s + f) / safe_e;
  s = t < T(0) ? clip01(-c / safe_a) : (t > T(1) ? clip01((b - c) / safe_a) : s);
  t = clip01(t);
  s = a > T(0) ? (e > T(0) ? s : clip01(-c / safe_a)) : T(0);
  t = e > T(0) ? (a > T(0) ? t : clip01(f / safe_e)) : T(0);
  T v[3];
  for (int i = 0; i < 3; ++i) v[i] = (p0[i] + s * d1[i]) - (q0[i] + t * d2[i]);
  return norm3(v);
}

// The static bounding shapes of the C colliders, link frame (one table slice).
template <typename T>
struct Shapes {
  const T* center;          // (C, 3) bounding-sphere centres (vertex means), metres
  const T* radius;          // (C,) bounding-sphere radii, metres
  const T* segment;         // (C, 2, 3) bounding-capsule segment ends, metres
  const T* capsule_radius;  // (C,) bounding-capsule radii, metres
};

// The posed bounding shapes of one state's colliders: the per-state part of the
// bounds, computed once for all its pairs. The buffers are the caller's (one per
// worker thread, reused state after state).
template <typename T>
struct Posed {
  std::vector<T> centres, segs, lengths;  // (C, 3), (C, 2, 3), (C,)
  T scale;                                // max |m| + max radius
  T margin_unit;                          // margin_eps * eps

  Posed(int64_t n_col, double margin_eps)
      : centres(3 * n_col),
        segs(6 * n_col),
        lengths(n_col),
        scale(0),
        margin_unit(static_cast<T>(margin_eps) * std::numeric_limits<T>::epsilon()) {}

  // Poses the shapes by the (C, 3, 3) rotations `rot` and (C, 3) translations `trans`.
  void pose(const Shapes<T>& shapes, const T* rot, const T* trans) {
    const int64_t n_col = static_cast<int64_t>(lengths.size());
    T max_coord = -std::numeric_limits<T>::infinity();
    T max_radius = -std::numeric_limits<T>::infinity();
    for (int64_t c = 0; c < n_col; ++c) {
      T* m = centres.data() + 3 * c;
      T* s = segs.data() + 6 * c;
      pose_point(rot + 9 * c, trans + 3 * c, shapes.center + 3 * c, m);
      pose_point(rot + 9 * c, trans + 3 * c, shapes.segment + 6 * c, s);
      pose_point(rot + 9 * c, trans + 3 * c, shapes.segment + 6 * c + 3, s + 3);
      T d[3] = {s[3] - s[0], s[4] - s[1], s[5] - s[2]};
      lengths[c] = norm3(d);
      for (int i = 0; i < 3; ++i) max_coord = internal::nan_max(max_coord, std::abs(m[i]));
      max_radius = internal::nan_max(max_radius, shapes.radius[c]);
    }
    scale = max_coord + max_radius;
  }

  // The pair (a, b)'s upper bound |m_a - m_b| and lower bound (both metres), for
  // collider indices already checked to be in [0, C).
  void pair(const Shapes<T>& shapes, int32_t a, int32_t b, T* lower, T* upper) const {
    const T* ma = centres.data() + 3 * a;
    const T* mb = centres.data() + 3 * b;
    T d[3] = {ma[0] - mb[0], ma[1] - mb[1], ma[2] - mb[2]};
    const T up = norm3(d);
    const T sphere = up - shapes.radius[a] - shapes.radius[b];
    const T* sa = segs.data() + 6 * a;
    const T* sb = segs.data() + 6 * b;
    const T margin = margin_unit * (lengths[a] + lengths[b] + scale);
    const T capsule = segment_distance(sa, sa + 3, sb, sb + 3) - shapes.capsule_radius[a] -
                      shapes.capsule_radius[b] - margin;
    *lower = internal::nan_max(sphere, capsule);
    *upper = up;
  }
};

}  // namespace bounds
}  // namespace dlgjk

#endif  // DLGJK_JAX_GEOMETRY_NATIVE_BOUNDS_MATH_H_
