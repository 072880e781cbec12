// The work of one state of dlgjk_jax._src.geometry.grouped (see grouped_check.cc for the
// rules of both modes): shared by the XLA FFI handler of grouped_check.cc and the
// direct entry of direct.cc, so that both run the same code.
#ifndef DLGJK_JAX_GEOMETRY_NATIVE_GROUPED_MATH_H_
#define DLGJK_JAX_GEOMETRY_NATIVE_GROUPED_MATH_H_

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "bounds_math.h"
#include "gjk_math.h"

namespace dlgjk {

template <typename T>
T nan_min(T a, T b) {  // jnp.minimum: NaN if either is NaN
  return (std::isnan(a) || std::isnan(b)) ? std::numeric_limits<T>::quiet_NaN()
                                          : std::min(a, b);
}

// The per-state work of one thread: its scratch buffers and the call's constants.
// `bounds` first, then `distances` (distance mode) or `verdicts` (check mode).
template <typename T>
struct StateCheck {
  const HullTable<T>& hulls;
  const Rules<T>& rules;
  int64_t n_col, n_pairs, n_groups;
  T free_tolerance;
  bounds::Posed<T> posed;
  std::vector<T> bound, dist, lower;
  std::vector<char> conv, ran;
  std::vector<int64_t> first;

  StateCheck(const HullTable<T>& h, const Rules<T>& r, int64_t c, int64_t k,
             int64_t g, double margin_eps, T free_tol)
      : hulls(h), rules(r), n_col(c), n_pairs(k), n_groups(g), free_tolerance(free_tol),
        posed(c, margin_eps), bound(k), dist(k), lower(k), conv(k), ran(k), first(g) {}

  struct Pose {
    int64_t slice;
    const T* rot;
    const T* trans;
    const int32_t* col_a;
    const int32_t* col_b;
  };

  bool valid(const Pose& s, int64_t p) const {
    return s.col_a[p] >= 0 && s.col_a[p] < n_col && s.col_b[p] >= 0 && s.col_b[p] < n_col;
  }

  // GJK on pair p (distance or check mode by `rules`), into dist/lower/conv.
  void query(const Pose& s, int64_t p) {
    QueryResult<T> res;
    if (!valid(s, p)) {
      res = uncertain_query<T>();
    } else {
      const int32_t a = s.col_a[p], b = s.col_b[p];
      const auto ha = hulls.posed(s.slice, a, s.rot + 9 * a, s.trans + 3 * a);
      const auto hb = hulls.posed(s.slice, b, s.rot + 9 * b, s.trans + 3 * b);
      res = posed_query(ha, hulls.info(s.slice, a), hb, hulls.info(s.slice, b), rules);
    }
    dist[p] = res.distance;
    lower[p] = res.lower_bound;
    conv[p] = res.converged;
    ran[p] = 1;
  }

  void bounds(const Pose& s, const bounds::Shapes<T>& shapes) {
    posed.pose(shapes, s.rot, s.trans);
    const T nan = std::numeric_limits<T>::quiet_NaN();
    for (int64_t p = 0; p < n_pairs; ++p) {
      T upper;
      if (valid(s, p)) {
        posed.pair(shapes, s.col_a[p], s.col_b[p], &bound[p], &upper);
      } else {
        bound[p] = nan;
      }
    }
  }

  // Distance mode (see the file comment); results per group into the out pointers.
  void distances(const Pose& s, const int32_t* owner, const bool* check, T* out_dist,
                 T* out_lower, bool* out_collide, bool* out_conv) {
    std::fill(first.begin(), first.end(), -1);
    for (int64_t p = 0; p < n_pairs; ++p) {
      const int64_t g = owner[p];
      ran[p] = 0;
      if (!check[g]) continue;
      const int64_t f = first[g];  // first smallest bound; NaN counts as smallest
      if (f < 0 || (!std::isnan(bound[f]) && (std::isnan(bound[p]) || bound[p] < bound[f]))) {
        first[g] = p;
      }
    }
    for (int64_t g = 0; g < n_groups; ++g) {
      if (first[g] >= 0) query(s, first[g]);
    }
    for (int64_t p = 0; p < n_pairs; ++p) {
      const int64_t g = owner[p];
      if (!check[g] || p == first[g]) continue;
      const T d1 = dist[first[g]];
      if ((!(bound[p] > d1) || !std::isfinite(bound[p])) && !(d1 == T(0))) query(s, p);
    }
    const T inf = std::numeric_limits<T>::infinity();
    for (int64_t g = 0; g < n_groups; ++g) {
      out_dist[g] = out_lower[g] = inf;
      out_collide[g] = false;
      out_conv[g] = true;
    }
    for (int64_t p = 0; p < n_pairs; ++p) {
      const int64_t g = owner[p];
      if (!check[g]) continue;
      const T d = ran[p] ? dist[p] : inf;
      const T lo = ran[p] ? lower[p] : bound[p];
      const bool c = ran[p] ? bool(conv[p]) : true;
      out_dist[g] = nan_min(out_dist[g], d);
      out_lower[g] = nan_min(out_lower[g], lo);
      out_conv[g] = out_conv[g] && c;
      out_collide[g] = out_collide[g] || !(c && lo > free_tolerance);
    }
  }

  // Check mode per collider pair, without groups and without the stop: out_collide[p]
  // is true where pair p collides or cannot be certified free (its bound, else its GJK
  // lower bound, not above free_tolerance, or GJK not converged). The survey of pairs
  // that collide in almost every state runs it.
  void pair_verdicts(const Pose& s, bool* out_collide) {
    for (int64_t p = 0; p < n_pairs; ++p) {
      bool collide = !(bound[p] > free_tolerance);
      if (collide) {
        query(s, p);
        collide = !(conv[p] && lower[p] > free_tolerance);
      }
      out_collide[p] = collide;
    }
  }

  // Check mode (see the file comment).
  void verdicts(const Pose& s, const int32_t* owner, const bool* check, T* out_dist,
                T* out_lower, bool* out_collide, bool* out_conv) {
    const T inf = std::numeric_limits<T>::infinity();
    const T nan = std::numeric_limits<T>::quiet_NaN();
    for (int64_t g = 0; g < n_groups; ++g) {
      out_dist[g] = check[g] ? nan : inf;
      out_lower[g] = inf;
      out_collide[g] = false;
      out_conv[g] = true;
    }
    int64_t stopped = -1;  // the group where the state stopped
    for (int64_t g = 0; g < n_groups && stopped < 0; ++g) {
      if (!check[g]) continue;
      for (int64_t p = 0; p < n_pairs && stopped < 0; ++p) {
        if (owner[p] != g) continue;
        T lo = bound[p];
        if (!(bound[p] > free_tolerance)) {
          query(s, p);
          lo = lower[p];
          if (!(conv[p] && lo > free_tolerance)) stopped = g;
        }
        out_lower[g] = nan_min(out_lower[g], lo);
      }
    }
    if (stopped < 0) return;
    for (int64_t g = stopped; g < n_groups; ++g) {
      if (!check[g]) continue;
      out_collide[g] = true;
      out_conv[g] = false;
      if (g > stopped) out_lower[g] = T(0);
    }
  }
};

}  // namespace dlgjk

#endif  // DLGJK_JAX_GEOMETRY_NATIVE_GROUPED_MATH_H_
