// The GJK maths of one posed query, shared by the distance and the check mode of
// gjk_posed.cc: a C++ lowering of dlgjk_jax/_src/geometry/gjk_distance.py (`gjk`, `init`,
// `step`, `nearest_on_simplex`, `finish`, `constants`, `centre`,
// `default_tolerance`), operation for operation, for one pair of posed hulls.
//
// Gilbert, Johnson, Keerthi, IEEE J. Robotics and Automation 4(2), 1988 (the
// iteration, Eqs. 11-12 of the paper's section 3, and the relative gap criterion);
// the sub-algorithm projects the origin onto the 8 faces of the simplex that hold
// its newest vertex with closed-form barycentric coordinates (Cramer's rule, signed
// lengths, areas and volumes, Montanari, Petrinic, Barbieri, ACM TOG 36(3), 2017).
// See gjk_distance.py's module docstring for the why of every rule; this file
// only says where it departs from the Python text:
//
// * Support points are found in each hull's own (link) frame: the support of
//   rot @ p + trans in direction d is the vertex maximising <p, rot^T d>, so only
//   the direction is rotated (3 x 3 products per hull instead of posing all V
//   vertices). The chosen vertex is then posed exactly as `pose_points` poses it
//   (sum over k of p_k rot[i, k], then + trans) and recentred (- centre). The
//   argmax breaks ties toward the first vertex, and a NaN score wins (jnp.argmax).
//   The scan is linear over all V vertices, in SIMD lanes over a per-call copy of
//   the table by coordinate (no hill-climbing: the table carries no vertex graph,
//   and the colliders have a few dozen vertices).
// * `nearest_on_simplex` skips the arithmetic of faces with an inactive vertex (the
//   Python text computes and then masks them); the faces it solves are solved alike.
// * `init`'s centroid difference uses each hull's vertex mean posed (rot @ mean +
//   trans), not the mean of the posed vertices: equal in exact arithmetic, and it
//   only picks the first support point.
// * The default tolerance TOLERANCE_EPS eps max(1, max |coordinate|) of the
//   recentred points is taken exactly, without posing every vertex: where a bound
//   (the hull's radius about its mean, with rounding margins) proves every recentred
//   coordinate <= 1, it is TOLERANCE_EPS eps; otherwise the extreme coordinates come
//   from the extreme scores along the rows of rot (rounding is monotone, so the
//   largest posed coordinate is the posing of the largest score).
// * A query with a NaN or infinite posed vertex is not iterated: `finish` returns
//   distance NaN, lower bound 0, not converged whatever the iterations did, so the
//   kernel returns that at once with 0 iterations.
//
// * Check mode (`Rules::check_only`, not in gjk_distance.py): a query also stops,
//   converged, once its certified lower bound exceeds `Rules::free_tolerance`.
//
// Plain float arithmetic in T (float or double), no fast-math, no FMA contraction
// (the build passes -ffp-contract=off): sums run left to right as written in
// Python. XLA's CPU compiler may fuse multiply-adds and so round differently in the
// last bit; results agree to rounding, not bit for bit.
#ifndef DLGJK_JAX_GEOMETRY_NATIVE_GJK_MATH_H_
#define DLGJK_JAX_GEOMETRY_NATIVE_GJK_MATH_H_

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

namespace dlgjk {

// The stopping rules of a call, from the Python side (one definition of each
// constant, in gjk_distance.py).
template <typename T>
struct Rules {
  int64_t iterations;     // GJK iteration bound, >= 1
  T tolerance_eps;        // gjk_distance.TOLERANCE_EPS
  T relative_gap_eps;     // gjk_distance.RELATIVE_GAP_EPS
  bool check_only;        // check mode: stop once the lower bound exceeds free_tolerance
  T free_tolerance;       // metres (check mode only)
};

// One collider of one query: its link-frame vertices and its pose.
template <typename T>
struct PosedHull {
  const T* points;   // (n, 3) link-frame vertices, metres, row-major
  int64_t n;         // number of vertices, >= 1
  const T* columns;  // (3, n_padded) the same vertices by coordinate (`soa_columns`)
  int64_t n_padded;  // n rounded up to whole vector lanes (kLanesBytes): the column stride
  int64_t n_scan;    // columns the scans read: the vertices before the table's padding
                     // (`distinct_count`), rounded up to whole lanes; <= n_padded
  const T* rot;      // (3, 3) row-major rotation, world = rot @ p + trans
  const T* trans;    // (3,) translation, metres
};

// Bytes of the vectors the vertex scans work in (GCC vector extensions: one SSE
// register on x86-64, one NEON register on aarch64; 32 bytes would be split into two
// and measured slower without AVX).
constexpr int kLanesBytes = 16;

template <typename T>
constexpr int64_t lanes() {
  return kLanesBytes / static_cast<int64_t>(sizeof(T));
}

template <typename T>
constexpr int64_t padded_count(int64_t n) {
  return (n + lanes<T>() - 1) / lanes<T>() * lanes<T>();
}

// The (3, padded_count(n)) coordinate columns of (n, 3) vertices, padded by repeating
// vertex 0 (a copy never beats the vertex it copies: the scan keeps the first maximum).
template <typename T>
inline void soa_columns(const T* points, int64_t n, T* out) {
  const int64_t np = padded_count<T>(n);
  for (int64_t j = 0; j < np; ++j) {
    const T* p = points + 3 * (j < n ? j : 0);
    for (int k = 0; k < 3; ++k) out[k * np + j] = p[k];
  }
}

// Per-collider data computed once per call (see `collider_info`).
template <typename T>
struct ColliderInfo {
  T mean[3];      // vertex mean in the link frame, metres (sum in order, / n)
  double radius;  // >= max_j |p_j - mean|, metres (rounded up)
  double max_abs; // largest |coordinate| of the link-frame vertices, metres
  bool finite;    // every coordinate finite
};

// Result of one query, as `State`/`finish` of gjk_distance.py leave it.
template <typename T>
struct QueryResult {
  T distance;          // metres; NaN for non-finite input, 0 on overlap
  T lower_bound;       // certified lower bound, metres, >= 0
  bool converged;
  int32_t ia[4], ib[4];  // simplex vertex indices into A's and B's vertices
  T lam[4];            // barycentric weights of the final face
  int32_t iterations;
};

namespace internal {

template <typename T>
inline T dot(const T* a, const T* b) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

template <typename T>
inline void cross(const T* a, const T* b, T* out) {
  out[0] = a[1] * b[2] - a[2] * b[1];
  out[1] = a[2] * b[0] - a[0] * b[2];
  out[2] = a[0] * b[1] - a[1] * b[0];
}

template <typename T>
inline bool is_nan(T x) {
  return x != x;
}

// jnp.maximum: NaN if either is NaN.
template <typename T>
inline T nan_max(T a, T b) {
  if (is_nan(a) || is_nan(b)) return std::numeric_limits<T>::quiet_NaN();
  return a > b ? a : b;
}

// pose_points for one vertex: sum over k of p[k] * rot[i, k], then + trans[i].
template <typename T>
inline void pose(const PosedHull<T>& h, const T* p, T* out) {
  for (int i = 0; i < 3; ++i) {
    const T* r = h.rot + 3 * i;
    out[i] = (p[0] * r[0] + p[1] * r[1] + p[2] * r[2]) + h.trans[i];
  }
}

template <typename T>
struct Lanes;
template <>
struct Lanes<float> {
  typedef float Real __attribute__((vector_size(kLanesBytes)));
  typedef int32_t Index __attribute__((vector_size(kLanesBytes)));
};
template <>
struct Lanes<double> {
  typedef double Real __attribute__((vector_size(kLanesBytes)));
  typedef int64_t Index __attribute__((vector_size(kLanesBytes)));
};

// First index of the largest score p_j . dl (jnp.argmax: the first maximum; a NaN
// score wins, the first one). The scores are those of the scalar expression
// p0 dl0 + p1 dl1 + p2 dl2, computed lane by lane: each lane keeps its first strict
// maximum, and the lanes' maxima are merged by value, then by smallest index.
template <typename T>
inline int64_t argmax_score(const PosedHull<T>& h, const T* dl) {
  using Real = typename Lanes<T>::Real;
  using Index = typename Lanes<T>::Index;
  constexpr int64_t L = lanes<T>();
  const T* xs = h.columns;
  const T* ys = h.columns + h.n_padded;
  const T* zs = h.columns + 2 * h.n_padded;
  const Real d0 = Real{} + dl[0], d1 = Real{} + dl[1], d2 = Real{} + dl[2];
  Real best = Real{} - std::numeric_limits<T>::infinity();
  Index best_index = Index{}, index = Index{}, nan = Index{};
  for (int64_t k = 0; k < L; ++k) index[k] = k;
  for (int64_t j = 0; j < h.n_scan; j += L) {
    Real x, y, z;
    __builtin_memcpy(&x, xs + j, sizeof(Real));
    __builtin_memcpy(&y, ys + j, sizeof(Real));
    __builtin_memcpy(&z, zs + j, sizeof(Real));
    const Real score = x * d0 + y * d1 + z * d2;
    const Index greater = score > best;
    best = greater ? score : best;
    best_index = greater ? index : best_index;
    nan |= score != score;
    index += L;
  }
  bool any_nan = false;
  for (int64_t k = 0; k < L; ++k) any_nan = any_nan || nan[k] != 0;
  if (any_nan) {  // the first NaN score (overflowing or NaN input; rare)
    for (int64_t j = 0; j < h.n; ++j) {
      const T* q = h.points + 3 * j;
      if (is_nan(q[0] * dl[0] + q[1] * dl[1] + q[2] * dl[2])) return j;
    }
  }
  T top = best[0];
  int64_t top_index = best_index[0];
  for (int64_t k = 1; k < L; ++k) {
    if (best[k] > top || (best[k] == top && best_index[k] < top_index)) {
      top = best[k];
      top_index = best_index[k];
    }
  }
  return top_index;
}

// (index, recentred posed point) of the support point of the hull in direction d
// (world axes): argmax_j <p_j, rot^T d> (`argmax_score`), posed and recentred.
template <typename T>
inline int32_t support(const PosedHull<T>& h, const T* c, const T* d, T* out) {
  T dl[3];
  for (int k = 0; k < 3; ++k) {
    dl[k] = h.rot[k] * d[0] + h.rot[3 + k] * d[1] + h.rot[6 + k] * d[2];
  }
  const int64_t best = argmax_score(h, dl);
  T world[3];
  pose(h, h.points + 3 * best, world);
  for (int i = 0; i < 3; ++i) out[i] = world[i] - c[i];
  return static_cast<int32_t>(best);
}

// The nearest point on the faces holding vertex 0 (`nearest_on_simplex`).
template <typename T>
struct Nearest {
  T lam[4];
  T v[3];
  bool member[4];
  T direction[3];
};

template <typename T>
inline void nearest_on_simplex(const T (*p)[3], const bool* m, Nearest<T>* out) {
  const T eps = std::numeric_limits<T>::epsilon();
  const T rtol = T(16) * eps;
  const T inf = std::numeric_limits<T>::infinity();
  T sq[4], e[4][3] = {}, ee[4] = {}, r[3];
  for (int i = 0; i < 4; ++i) sq[i] = dot(p[i], p[i]);
  for (int j = 1; j < 4; ++j) {
    if (!m[j]) continue;
    for (int c = 0; c < 3; ++c) e[j][c] = p[j][c] - p[0][c];
    ee[j] = dot(e[j], e[j]);
  }
  for (int c = 0; c < 3; ++c) r[c] = -p[0][c];

  // 8 faces: vertex, edges (0,1) (0,2) (0,3), triangles (0,1,2) (0,1,3) (0,2,3), tetrahedron.
  T lams[8][4] = {};
  T dirs[8][3] = {};
  T d2s[8] = {};
  bool oks[8];
  const int dims[8] = {0, 1, 1, 1, 2, 2, 2, 3};
  lams[0][0] = T(1);
  d2s[0] = sq[0];
  oks[0] = m[0];
  for (int c = 0; c < 3; ++c) dirs[0][c] = p[0][c];
  // Faces with an inactive vertex are not valid (the Python text computes them and
  // masks them out); their arithmetic is skipped, their `ok` stays false.
  for (int j = 1; j < 4; ++j) {
    oks[j] = false;
    if (!m[j]) continue;
    bool ok = ee[j] > rtol * (sq[0] + sq[j]);
    T t = ok ? dot(r, e[j]) / ee[j] : T(0);
    ok = ok && (t > 0) && (t < 1);
    T pt[3];
    for (int c = 0; c < 3; ++c) pt[c] = p[0][c] + t * e[j][c];
    T s = ok ? dot(pt, e[j]) / ee[j] : T(0);
    for (int c = 0; c < 3; ++c) dirs[j][c] = pt[c] - s * e[j][c];
    lams[j][0] = T(1) - t;
    lams[j][j] = t;
    d2s[j] = dot(pt, pt);
    oks[j] = ok;
  }
  const int tri[3][2] = {{1, 2}, {1, 3}, {2, 3}};
  for (int f = 0; f < 3; ++f) {
    const int j = tri[f][0], k = tri[f][1];
    oks[4 + f] = false;
    if (!(m[j] && m[k])) continue;
    T n[3], tmp[3];
    cross(e[j], e[k], n);
    T nn = dot(n, n);
    bool ok = nn > rtol * ee[j] * ee[k];
    cross(r, e[k], tmp);
    T lj = ok ? dot(n, tmp) / nn : T(0);
    cross(e[j], r, tmp);
    T lk = ok ? dot(n, tmp) / nn : T(0);
    ok = ok && (lj > 0) && (lk > 0) && (lj + lk < 1);
    T h = ok ? dot(p[0], n) / nn : T(0);
    for (int c = 0; c < 3; ++c) dirs[4 + f][c] = h * n[c];
    lams[4 + f][0] = T(1) - lj - lk;
    lams[4 + f][j] = lj;
    lams[4 + f][k] = lk;
    d2s[4 + f] = h * dot(p[0], n);
    oks[4 + f] = ok;
  }
  oks[7] = false;
  if (m[1] && m[2] && m[3]) {
    T c23[3], tmp[3];
    cross(e[2], e[3], c23);
    T vol = dot(e[1], c23);
    bool ok = vol * vol > rtol * rtol * ee[1] * ee[2] * ee[3];
    T mu1 = ok ? dot(r, c23) / vol : T(0);
    cross(r, e[3], tmp);
    T mu2 = ok ? dot(e[1], tmp) / vol : T(0);
    cross(e[2], r, tmp);
    T mu3 = ok ? dot(e[1], tmp) / vol : T(0);
    ok = ok && (mu1 > 0) && (mu2 > 0) && (mu3 > 0) && (mu1 + mu2 + mu3 < 1);
    lams[7][0] = T(1) - mu1 - mu2 - mu3;
    lams[7][1] = mu1;
    lams[7][2] = mu2;
    lams[7][3] = mu3;
    d2s[7] = T(0);
    oks[7] = ok;
  }
  // Ties within rounding go to the larger face (argmin, first minimum, first NaN).
  T scale2 = sq[0] * T(m[0]);
  for (int i = 1; i < 4; ++i) scale2 = nan_max(scale2, sq[i] * T(m[i]));
  int best = 0;
  T best_value = (oks[0] ? d2s[0] : inf) - (T(dims[0]) * (T(8) * eps)) * scale2;
  if (!is_nan(best_value)) {
    for (int f = 1; f < 8; ++f) {
      T value = (oks[f] ? d2s[f] : inf) - (T(dims[f]) * (T(8) * eps)) * scale2;
      if (value < best_value) {
        best_value = value;
        best = f;
      } else if (is_nan(value)) {
        best = f;
        break;
      }
    }
  }
  bool any = false;
  for (int i = 0; i < 4; ++i) {
    out->lam[i] = lams[best][i];
    out->member[i] = lams[best][i] > 0;
    any = any || out->member[i];
  }
  if (!any) {
    for (int i = 0; i < 4; ++i) out->member[i] = m[i];
  }
  for (int c = 0; c < 3; ++c) {
    out->v[c] = out->lam[0] * p[0][c] + out->lam[1] * p[1][c] + out->lam[2] * p[2][c] +
                out->lam[3] * p[3][c];
    out->direction[c] = dirs[best][c];
  }
}

// Loop state of one query (`State`), plus each simplex vertex's points on A and B.
template <typename T>
struct State {
  int32_t i;
  int32_t ia[4], ib[4];
  T simplex[4][3];  // a[ia] - b[ib], recentred
  T on_a[4][3];     // a[ia], recentred (for `finish`)
  T on_b[4][3];     // b[ib], recentred
  bool mask[4];
  T lam[4];
  T lower;
  bool overlap, converged, done;
};

// `step`: one GJK iteration.
template <typename T>
inline void step(const PosedHull<T>& a, const PosedHull<T>& b, const T* c, T tol,
                 T relative_gap_eps, State<T>* st) {
  Nearest<T> near;
  nearest_on_simplex<T>(st->simplex, st->mask, &near);
  const T* v = near.v;
  T vv = dot(v, v);
  T norm_v = std::sqrt(vv);
  T u[3];
  T uu = dot(near.direction, near.direction);
  for (int k = 0; k < 3; ++k) u[k] = uu > 0 ? near.direction[k] : v[k];
  T norm_u = std::sqrt(uu > 0 ? uu : vv);
  T minus_u[3] = {-u[0], -u[1], -u[2]};
  T pa[3], pb[3], w[3];
  int32_t ja = support(a, c, minus_u, pa);
  int32_t jb = support(b, c, u, pb);
  for (int k = 0; k < 3; ++k) w[k] = pa[k] - pb[k];
  T uw = norm_u > 0 ? dot(u, w) / norm_u : T(0);
  T lower = nan_max(st->lower, uw);
  bool overlap = norm_v <= tol;
  bool repeated = false, cycling = false;
  for (int k = 0; k < 4; ++k) {
    bool same = st->ia[k] == ja && st->ib[k] == jb;
    repeated = repeated || (near.member[k] && same);
    cycling = cycling || (st->mask[k] && same);
  }
  const T rel = relative_gap_eps * std::numeric_limits<T>::epsilon();
  bool converged = overlap || repeated || (norm_v - uw <= tol + rel * norm_v);
  bool done = converged || cycling;
  bool grow = !done;

  // Next simplex: w first (unless done), then the face's vertices in order.
  State<T> next{};
  int count = 0;
  for (int k = 0; k < 4; ++k) {
    if (!near.member[k]) continue;
    int slot = count + (grow ? 1 : 0);
    ++count;
    if (slot >= 4) continue;
    next.ia[slot] = st->ia[k];
    next.ib[slot] = st->ib[k];
    next.lam[slot] = near.lam[k];
    for (int q = 0; q < 3; ++q) {
      next.simplex[slot][q] = st->simplex[k][q];
      next.on_a[slot][q] = st->on_a[k][q];
      next.on_b[slot][q] = st->on_b[k][q];
    }
  }
  if (grow) {
    next.ia[0] = ja;
    next.ib[0] = jb;
    for (int q = 0; q < 3; ++q) {
      next.simplex[0][q] = w[q];
      next.on_a[0][q] = pa[q];
      next.on_b[0][q] = pb[q];
    }
  }
  for (int k = 0; k < 4; ++k) next.mask[k] = k < count + (grow ? 1 : 0);
  next.i = st->i + 1;
  next.lower = lower;
  next.overlap = overlap;
  next.converged = converged;
  next.done = done;
  *st = next;
}

// Smallest and largest score p_j . dir over the hull's vertices (the padding copies
// change neither); false if a score is NaN.
template <typename T>
inline bool score_range(const PosedHull<T>& h, const T* dir, T* lo, T* hi) {
  using Real = typename Lanes<T>::Real;
  using Index = typename Lanes<T>::Index;
  constexpr int64_t L = lanes<T>();
  const T* xs = h.columns;
  const T* ys = h.columns + h.n_padded;
  const T* zs = h.columns + 2 * h.n_padded;
  const Real d0 = Real{} + dir[0], d1 = Real{} + dir[1], d2 = Real{} + dir[2];
  Real top = Real{} - std::numeric_limits<T>::infinity(), bottom = -top;
  Index nan = Index{};
  for (int64_t j = 0; j < h.n_scan; j += L) {
    Real x, y, z;
    __builtin_memcpy(&x, xs + j, sizeof(Real));
    __builtin_memcpy(&y, ys + j, sizeof(Real));
    __builtin_memcpy(&z, zs + j, sizeof(Real));
    const Real score = x * d0 + y * d1 + z * d2;
    top = score > top ? score : top;
    bottom = score < bottom ? score : bottom;
    nan |= score != score;
  }
  *lo = bottom[0];
  *hi = top[0];
  for (int64_t k = 0; k < L; ++k) {
    if (nan[k] != 0) return false;
    *lo = bottom[k] < *lo ? bottom[k] : *lo;
    *hi = top[k] > *hi ? top[k] : *hi;
  }
  return true;
}

// `constants`: the recentred frame's origin (`centre`) and the default tolerance
// TOLERANCE_EPS eps max(1, max |coordinate|) of the recentred points; false where a
// posed vertex is not finite.
template <typename T>
inline bool frame(const PosedHull<T>& a, const ColliderInfo<T>& ia, const PosedHull<T>& b,
                  const ColliderInfo<T>& ib, T tolerance_eps, T* c, T* tol) {
  const T eps = std::numeric_limits<T>::epsilon();
  T a0[3], b0[3];
  pose(a, a.points, a0);
  pose(b, b.points, b0);
  for (int k = 0; k < 3; ++k) c[k] = T(0.5) * a0[k] + T(0.5) * b0[k];
  const PosedHull<T>* hulls[2] = {&a, &b};
  const ColliderInfo<T>* infos[2] = {&ia, &ib};
  // Fast proof that every recentred coordinate is <= 1 (then the tolerance is
  // TOLERANCE_EPS eps): with m the vertex mean and r the radius about it,
  // |(rot p)_i + t_i - c_i| <= |rot_i| r + |(rot m)_i + t_i - c_i| (Cauchy-Schwarz on
  // row i), in double, with 16 eps of margin for the rounding of the posing in T.
  bool small = ia.finite && ib.finite;
  for (int s = 0; s < 2 && small; ++s) {
    const PosedHull<T>& h = *hulls[s];
    const ColliderInfo<T>& info = *infos[s];
    for (int i = 0; i < 3 && small; ++i) {
      const T* r = h.rot + 3 * i;
      double row2 = 0, row1 = 0, centre_i = double(h.trans[i]) - double(c[i]);
      for (int k = 0; k < 3; ++k) {
        row2 += double(r[k]) * double(r[k]);
        row1 += std::fabs(double(r[k]));
        centre_i += double(r[k]) * double(info.mean[k]);
      }
      double bound = std::sqrt(row2) * info.radius + std::fabs(centre_i);
      double scale = row1 * info.max_abs + std::fabs(double(h.trans[i])) +
                     std::fabs(double(c[i])) + 1.0;
      small = bound + 16.0 * double(eps) * scale < 1.0;  // false for NaN
    }
  }
  T scale = T(0);
  if (!small) {
    // Exactly: coordinate i of a posed vertex is fl(fl(s_j + t_i) - c_i) with s_j the
    // score of vertex j in direction rot_i, and rounding is monotone, so the largest
    // and smallest coordinates are those of the largest and smallest scores.
    for (int s = 0; s < 2; ++s) {
      const PosedHull<T>& h = *hulls[s];
      for (int i = 0; i < 3; ++i) {
        T lo, hi;
        if (!score_range(h, h.rot + 3 * i, &lo, &hi)) return false;
        const T world_lo = lo + h.trans[i], world_hi = hi + h.trans[i];
        const T y_lo = world_lo - c[i], y_hi = world_hi - c[i];
        if (!(std::isfinite(world_lo) && std::isfinite(world_hi) && std::isfinite(y_lo) &&
              std::isfinite(y_hi))) {
          return false;
        }
        scale = std::max(scale, std::max(std::fabs(y_lo), std::fabs(y_hi)));
      }
    }
  }
  *tol = tolerance_eps * eps * (scale > T(1) ? scale : T(1));
  return true;
}

// `init`: the support point of the centroid difference.
template <typename T>
inline void init(const PosedHull<T>& a, const ColliderInfo<T>& ia, const PosedHull<T>& b,
                 const ColliderInfo<T>& ib, const T* c, State<T>* st) {
  T ma[3], mb[3], v0[3], minus_v0[3];
  pose(a, ia.mean, ma);
  pose(b, ib.mean, mb);
  for (int k = 0; k < 3; ++k) {
    v0[k] = (ma[k] - c[k]) - (mb[k] - c[k]);
    minus_v0[k] = -v0[k];
  }
  *st = State<T>{};
  T pa[3], pb[3];
  st->ia[0] = support(a, c, minus_v0, pa);
  st->ib[0] = support(b, c, v0, pb);
  for (int k = 0; k < 3; ++k) {
    st->simplex[0][k] = pa[k] - pb[k];
    st->on_a[0][k] = pa[k];
    st->on_b[0][k] = pb[k];
  }
  st->mask[0] = true;
  st->lam[0] = T(1);
}

// `finish`: distance from the final weights, the certified bound, the flags.
template <typename T>
inline void finish(const State<T>& st, QueryResult<T>* out) {
  T near_a[3], near_b[3], v[3];
  for (int k = 0; k < 3; ++k) {
    near_a[k] = st.lam[0] * st.on_a[0][k] + st.lam[1] * st.on_a[1][k] +
                st.lam[2] * st.on_a[2][k] + st.lam[3] * st.on_a[3][k];
    near_b[k] = st.lam[0] * st.on_b[0][k] + st.lam[1] * st.on_b[1][k] +
                st.lam[2] * st.on_b[2][k] + st.lam[3] * st.on_b[3][k];
    v[k] = near_a[k] - near_b[k];
  }
  T vv = dot(v, v);
  bool positive = (vv > 0) && !st.overlap;
  T lower = st.overlap ? T(0) : nan_max(st.lower, T(0));
  bool certain = std::isfinite(vv) && std::isfinite(st.lower);
  out->distance = positive ? std::sqrt(vv) : T(0);
  out->lower_bound = certain ? lower : T(0);
  out->converged = st.converged && certain;
  for (int k = 0; k < 4; ++k) {
    out->ia[k] = st.ia[k];
    out->ib[k] = st.ib[k];
    out->lam[k] = st.lam[k];
  }
  out->iterations = st.i;
}

}  // namespace internal

// Link-frame vertex mean, radius about it, largest |coordinate| and finiteness of
// one (n, 3) collider.
template <typename T>
inline ColliderInfo<T> collider_info(const T* points, int64_t n) {
  ColliderInfo<T> info{};
  info.finite = true;
  T sum[3] = {T(0), T(0), T(0)};
  for (int64_t j = 0; j < n; ++j) {
    for (int k = 0; k < 3; ++k) {
      T x = points[3 * j + k];
      sum[k] += x;
      info.finite = info.finite && std::isfinite(x);
      info.max_abs = std::max(info.max_abs, std::fabs(double(x)));
    }
  }
  for (int k = 0; k < 3; ++k) info.mean[k] = sum[k] / T(n);
  for (int64_t j = 0; j < n; ++j) {
    double r2 = 0;
    for (int k = 0; k < 3; ++k) {
      double d = double(points[3 * j + k]) - double(info.mean[k]);
      r2 += d * d;
    }
    info.radius = std::max(info.radius, std::sqrt(r2));
  }
  info.radius *= 1.0 + 1e-12;  // the double rounding of the sums above
  return info;
}

// 1 + the last row of (n, 3) vertices that differs from row 0 (bitwise): the rows after
// it are the padding of a table whose colliders have fewer vertices than its widest
// (`collider_tables` repeats a collider's first vertex). A copy of vertex 0 never beats
// vertex 0 in a scan (the first maximum is kept; a NaN row 0 is found first), so the
// scans skip them and give the same index; means and bounds still read all n rows.
template <typename T>
inline int64_t distinct_count(const T* points, int64_t n) {
  for (int64_t j = n - 1; j > 0; --j) {
    if (std::memcmp(points + 3 * j, points, 3 * sizeof(T)) != 0) return j + 1;
  }
  return 1;
}

// Every collider of a (S, C, V, 3) vertex table (S slices of C colliders, S = 1 unless
// the table is batched) prepared once per call: its `collider_info` and its
// coordinate columns (`soa_columns`), so that `posed` makes a query's PosedHull.
template <typename T>
class HullTable {
 public:
  HullTable(const T* data, int64_t n_slices, int64_t n_col, int64_t n_vert)
      : data_(data),
        n_col_(n_col),
        n_vert_(n_vert),
        n_padded_(padded_count<T>(n_vert)),
        info_(n_slices * n_col),
        scan_(n_slices * n_col),
        columns_(n_slices * n_col * 3 * n_padded_) {
    for (int64_t s = 0; s < n_slices * n_col; ++s) {
      info_[s] = collider_info(data + s * n_vert * 3, n_vert);
      scan_[s] = padded_count<T>(distinct_count(data + s * n_vert * 3, n_vert));
      soa_columns(data + s * n_vert * 3, n_vert, columns_.data() + s * 3 * n_padded_);
    }
  }

  // Collider k (in [0, C)) of table slice `slice`, posed by (3, 3) rot and (3,) trans.
  PosedHull<T> posed(int64_t slice, int64_t k, const T* rot, const T* trans) const {
    const int64_t s = slice * n_col_ + k;
    return PosedHull<T>{data_ + s * n_vert_ * 3, n_vert_, columns_.data() + s * 3 * n_padded_,
                        n_padded_, scan_[s], rot, trans};
  }

  const ColliderInfo<T>& info(int64_t slice, int64_t k) const { return info_[slice * n_col_ + k]; }

 private:
  const T* data_;
  int64_t n_col_, n_vert_, n_padded_;
  std::vector<ColliderInfo<T>> info_;
  std::vector<int64_t> scan_;  // PosedHull::n_scan of each collider
  std::vector<T> columns_;
};

// Result of a query that did not run (`need` false): never the minimum, free.
template <typename T>
inline QueryResult<T> skipped_query() {
  QueryResult<T> out{};
  out.distance = std::numeric_limits<T>::infinity();
  out.lower_bound = std::numeric_limits<T>::infinity();
  out.converged = true;
  return out;
}

// Result of a query with a non-finite posed vertex or an invalid collider index.
template <typename T>
inline QueryResult<T> uncertain_query() {
  QueryResult<T> out{};
  out.distance = std::numeric_limits<T>::quiet_NaN();
  out.lower_bound = T(0);
  out.converged = false;
  return out;
}

// One query: `gjk(pose_points(A), pose_points(B), iterations=rules.iterations)` with
// its final face. With `rules.check_only`, the query also stops, converged, as soon as
// its certified lower bound exceeds `rules.free_tolerance` (a verdict of "free"; its
// distance is then only an upper bound).
template <typename T>
inline QueryResult<T> posed_query(const PosedHull<T>& a, const ColliderInfo<T>& info_a,
                                  const PosedHull<T>& b, const ColliderInfo<T>& info_b,
                                  const Rules<T>& rules) {
  T c[3], tol;
  if (!internal::frame(a, info_a, b, info_b, rules.tolerance_eps, c, &tol)) {
    return uncertain_query<T>();
  }
  internal::State<T> st;
  internal::init(a, info_a, b, info_b, c, &st);
  while (st.i < rules.iterations && !st.done) {
    internal::step(a, b, c, tol, rules.relative_gap_eps, &st);
    if (rules.check_only && !st.overlap && st.lower > rules.free_tolerance) {
      st.converged = true;  // separation certified (even where rounding made it cycle)
      st.done = true;
    }
  }
  QueryResult<T> out;
  internal::finish(st, &out);
  return out;
}

}  // namespace dlgjk

#endif  // DLGJK_JAX_GEOMETRY_NATIVE_GJK_MATH_H_
