// The EPA maths of one posed query, for the signed distance of gjk_posed.cc: a C++
// lowering of dlgjk_jax/_src/geometry/epa.py (`seed`, `step`, `iterate`, `finish`) and
// of `signed_distance.signed_distance`'s rule, operation for operation, for one pair
// of posed hulls, from the final GJK state of gjk_math.h.
//
// See epa.py's module docstring for the why of every rule: the seed (tetrahedron,
// bipyramid or spindle), the fixed arrays of `epa_size(iterations)` vertices and
// faces, the nearest face, the faces seen from the new point joined to it, the
// horizon of at most `horizon` edges compacted in face-major order, new faces placed
// in the free slots by rank, the refused step (not one simple cycle of r + 2 edges,
// or no room) and the bracket [d_P, h_C(n)]. This file only says where it departs
// from the Python text:
//
// * Support points are found in each hull's own frame (gjk_math.h's `support`), and
//   each polytope vertex keeps its points on A and B (recentred), from which
//   `finish` takes the witness points; the Python text poses the vertices again.
// * Only the seed that is used is built (the Python text builds the bipyramid and
//   the spindle and picks one), and the faces' planes are computed for valid faces
//   only (the others are never usable).
// * The visible region grows by sweeps over the faces until nothing changes, as the
//   Python `while_loop` does; the fixed point is the same.
//
// Plain float arithmetic in T, no FMA contraction, as gjk_math.h.
#ifndef DLGJK_JAX_GEOMETRY_NATIVE_EPA_MATH_H_
#define DLGJK_JAX_GEOMETRY_NATIVE_EPA_MATH_H_

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <utility>
#include <vector>

#include "gjk_math.h"

namespace dlgjk {

// The EPA rules of a call, from the Python side (epa.py defines each).
template <typename T>
struct EpaRules {
  int64_t iterations;     // EPA iteration bound, >= 1
  int64_t horizon;        // epa.HORIZON
  T relative_gap_eps;     // gjk_distance.RELATIVE_GAP_EPS
  double axis[3];         // epa._AXIS: the spindle's axis where GJK's simplex is a point
  double ring[3];         // epa._RING_ANGLES, radians
};

// Slots for vertices and faces (`epa._size`).
inline int64_t epa_size(int64_t iterations) { return 6 + 2 * iterations + 2; }

// The largest iteration bound a call may ask for (`gjk_distance.MAX_ITERATIONS`) and the
// largest horizon: the polytope's scratch stays small and its int32 indices in range.
constexpr int64_t kMaxIterations = int64_t{1} << 16;
constexpr int64_t kMaxHorizon = 4096;

// One query's polytope, in arrays reused across the queries of a thread.
template <typename T>
struct Polytope {
  explicit Polytope(int64_t iterations, int64_t horizon)
      : size(epa_size(iterations)),
        verts(3 * size), on_a(3 * size), on_b(3 * size), ia(size), ib(size),
        faces(3 * size), adj(3 * size), valid(size), unit(3 * size), dist(size),
        usable(size), seen(size), region(size), next_region(size),
        starts(size), ends(size), start_of(size), end_of(size), edges(horizon),
        slot(horizon), e_start(horizon), e_end(horizon), e_across(horizon),
        e_back(horizon) {}
  int64_t size;
  std::vector<T> verts, on_a, on_b;  // (size, 3) points of C, of A and of B, recentred
  std::vector<int32_t> ia, ib;       // (size,) vertex indices into A and B
  std::vector<int32_t> faces, adj;   // (size, 3) vertex indices, faces across each edge
  std::vector<char> valid;           // (size,)
  int64_t nv = 0;                    // vertices used
  int32_t i = 0;                     // iterations done
  T upper = T(0);                    // least support value found
  bool converged = false, done = false;
  // scratch of `step`
  std::vector<T> unit, dist;
  std::vector<char> usable, seen, region, next_region;
  std::vector<int32_t> starts, ends, start_of, end_of, edges, slot;
  std::vector<int32_t> e_start, e_end, e_across, e_back;  // per horizon edge
};

// Result of one signed-distance query (`signed_distance.SignedDistance` and the face
// that gives its value).
template <typename T>
struct SignedResult {
  T signed_distance;     // metres: > 0 only where GJK certified the separation
  T lower_bound;         // GJK's certified lower bound, metres
  bool converged;        // GJK converged (apart) or EPA's bracket closed (inside)
  int32_t ia[4], ib[4];  // the face of the value: GJK's simplex, or EPA's nearest face
  T lam[4];              // its barycentric weights (EPA's 4th is 0)
};

namespace internal {

constexpr int kTetra[4][3] = {{0, 1, 2}, {0, 3, 1}, {1, 3, 2}, {0, 2, 3}};
constexpr int kBipyramid[6][3] = {{0, 1, 3}, {1, 2, 3}, {2, 0, 3},
                                  {1, 0, 4}, {2, 1, 4}, {0, 2, 4}};
constexpr int kSpindle[6][3] = {{0, 2, 3}, {0, 3, 4}, {0, 4, 2},
                                {1, 3, 2}, {1, 4, 3}, {1, 2, 4}};

// (index into A, index into B) and the point of C = A - B in direction d
// (`support.difference_support`), with its points on A and B.
template <typename T>
inline void difference_support(const PosedHull<T>& a, const PosedHull<T>& b, const T* c,
                               const T* d, int32_t* ja, int32_t* jb, T* w, T* pa, T* pb) {
  const T minus_d[3] = {-d[0], -d[1], -d[2]};
  *ja = support(a, c, d, pa);
  *jb = support(b, c, minus_d, pb);
  for (int k = 0; k < 3; ++k) w[k] = pa[k] - pb[k];
}

// The face across each edge (v_k, v_k+1) of a closed, consistently wound triangulation
// (`epa._adjacency`).
inline void adjacency(const int (*faces)[3], int n, int32_t* adj) {
  for (int f = 0; f < n; ++f) {
    for (int k = 0; k < 3; ++k) {
      const int s = faces[f][(k + 1) % 3], e = faces[f][k];
      for (int g = 0; g < n; ++g) {
        for (int l = 0; l < 3; ++l) {
          if (faces[g][l] == s && faces[g][(l + 1) % 3] == e) adj[3 * f + k] = g;
        }
      }
    }
  }
}

template <typename T>
inline void add_vertex(Polytope<T>* p, int32_t ja, int32_t jb, const T* w, const T* pa,
                       const T* pb) {
  const int64_t v = p->nv;
  p->ia[v] = ja;
  p->ib[v] = jb;
  for (int k = 0; k < 3; ++k) {
    p->verts[3 * v + k] = w[k];
    p->on_a[3 * v + k] = pa[k];
    p->on_b[3 * v + k] = pb[k];
  }
  p->nv = v + 1;
}

// `epa.seed`: the first polytope from GJK's final state.
template <typename T>
inline void seed(const PosedHull<T>& a, const PosedHull<T>& b, const T* c,
                 const State<T>& st, const EpaRules<T>& rules, Polytope<T>* p) {
  const int64_t size = p->size;
  p->nv = 0;
  p->i = 0;
  p->upper = std::numeric_limits<T>::infinity();
  p->converged = false;
  p->done = !st.overlap;
  const int k = int(st.mask[0]) + int(st.mask[1]) + int(st.mask[2]) + int(st.mask[3]);
  const int (*table)[3];
  int n_faces;
  int32_t ja, jb;
  T w[3], pa[3], pb[3];
  if (st.mask[3]) {  // GJK's tetrahedron
    for (int v = 0; v < 4; ++v) {
      add_vertex(p, st.ia[v], st.ib[v], st.simplex[v], st.on_a[v], st.on_b[v]);
    }
    table = kTetra;
    n_faces = 4;
  } else if (k == 3) {  // the bipyramid over GJK's triangle
    for (int v = 0; v < 3; ++v) {
      add_vertex(p, st.ia[v], st.ib[v], st.simplex[v], st.on_a[v], st.on_b[v]);
    }
    T e1[3], e2[3], n[3], minus_n[3];
    for (int q = 0; q < 3; ++q) {
      e1[q] = st.simplex[1][q] - st.simplex[0][q];
      e2[q] = st.simplex[2][q] - st.simplex[0][q];
    }
    cross(e1, e2, n);
    for (int q = 0; q < 3; ++q) minus_n[q] = -n[q];
    difference_support(a, b, c, n, &ja, &jb, w, pa, pb);
    add_vertex(p, ja, jb, w, pa, pb);
    difference_support(a, b, c, minus_n, &ja, &jb, w, pa, pb);
    add_vertex(p, ja, jb, w, pa, pb);
    table = kBipyramid;
    n_faces = 6;
  } else {  // the spindle around GJK's segment, or a segment of C along `axis`
    if (k == 2) {
      for (int v = 0; v < 2; ++v) {
        add_vertex(p, st.ia[v], st.ib[v], st.simplex[v], st.on_a[v], st.on_b[v]);
      }
    } else {
      T d[3], minus_d[3];
      for (int q = 0; q < 3; ++q) {
        d[q] = static_cast<T>(rules.axis[q]);
        minus_d[q] = -d[q];
      }
      difference_support(a, b, c, minus_d, &ja, &jb, w, pa, pb);
      add_vertex(p, ja, jb, w, pa, pb);
      difference_support(a, b, c, d, &ja, &jb, w, pa, pb);
      add_vertex(p, ja, jb, w, pa, pb);
    }
    // `epa._ring`: C's support points normal to the line, 120 degrees apart
    const T* p0 = &p->verts[0];
    const T* p1 = &p->verts[3];
    const T tiny = std::numeric_limits<T>::min();
    T line[3], u[3], v[3], eye[3] = {T(0), T(0), T(0)};
    for (int q = 0; q < 3; ++q) line[q] = p1[q] - p0[q];
    int smallest = 0;
    for (int q = 1; q < 3; ++q) {
      if (std::fabs(line[q]) < std::fabs(line[smallest])) smallest = q;
    }
    eye[smallest] = T(1);
    cross(line, eye, u);
    const T uu = std::sqrt(std::max(dot(u, u), tiny));
    for (int q = 0; q < 3; ++q) u[q] = u[q] / uu;
    cross(line, u, v);
    const T ll = std::sqrt(std::max(dot(line, line), tiny));
    for (int q = 0; q < 3; ++q) v[q] = v[q] / ll;
    for (int r = 0; r < 3; ++r) {
      const T cs = static_cast<T>(std::cos(rules.ring[r]));
      const T sn = static_cast<T>(std::sin(rules.ring[r]));
      T d[3];
      for (int q = 0; q < 3; ++q) d[q] = cs * u[q] + sn * v[q];
      difference_support(a, b, c, d, &ja, &jb, w, pa, pb);
      add_vertex(p, ja, jb, w, pa, pb);
    }
    table = kSpindle;
    n_faces = 6;
  }
  for (int64_t f = 0; f < size; ++f) {
    p->valid[f] = f < n_faces;
    for (int q = 0; q < 3; ++q) {
      p->faces[3 * f + q] = f < n_faces ? table[f][q] : 0;
      p->adj[3 * f + q] = 0;
    }
  }
  adjacency(table, n_faces, p->adj.data());
  // one winding for all faces: outward when the signed volume about the centroid is > 0
  T centroid[3] = {T(0), T(0), T(0)};
  for (int64_t v = 0; v < p->nv; ++v) {
    for (int q = 0; q < 3; ++q) centroid[q] += p->verts[3 * v + q];
  }
  for (int q = 0; q < 3; ++q) centroid[q] = centroid[q] / T(p->nv);
  T total = T(0);
  for (int f = 0; f < n_faces; ++f) {
    T r[3][3], x[3];
    for (int s = 0; s < 3; ++s) {
      for (int q = 0; q < 3; ++q) r[s][q] = p->verts[3 * table[f][s] + q] - centroid[q];
    }
    cross(r[1], r[2], x);
    total += dot(r[0], x);
  }
  if (total < 0) {
    for (int f = 0; f < n_faces; ++f) {
      std::swap(p->faces[3 * f + 1], p->faces[3 * f + 2]);
      std::swap(p->adj[3 * f + 0], p->adj[3 * f + 2]);
    }
  }
}

// `epa.face_planes` for every valid face: unit outward normals, plane distances
// from the origin, usable (valid and not degenerate).
template <typename T>
inline void face_planes(Polytope<T>* p) {
  const T eps = std::numeric_limits<T>::epsilon();
  const T limit = (T(64) * eps) * (T(64) * eps);
  for (int64_t f = 0; f < p->size; ++f) {
    p->usable[f] = false;
    if (!p->valid[f]) continue;
    const T* v0 = &p->verts[3 * p->faces[3 * f]];
    const T* v1 = &p->verts[3 * p->faces[3 * f + 1]];
    const T* v2 = &p->verts[3 * p->faces[3 * f + 2]];
    T e1[3], e2[3], n[3];
    for (int q = 0; q < 3; ++q) {
      e1[q] = v1[q] - v0[q];
      e2[q] = v2[q] - v0[q];
    }
    cross(e1, e2, n);
    const T nn = dot(n, n);
    const T scale = std::max(dot(e1, e1), dot(e2, e2));
    const bool ok = (nn > limit * scale * scale) && (scale > 0);
    const T norm = std::sqrt(ok ? nn : T(1));
    T* u = &p->unit[3 * f];
    for (int q = 0; q < 3; ++q) u[q] = n[q] / norm;
    p->dist[f] = dot(u, v0);
    p->usable[f] = ok;
  }
}

// `epa._nearest`: the usable face nearest the origin (first minimum, a NaN wins), or
// -1 where none is usable.
template <typename T>
inline int64_t nearest_face(const Polytope<T>& p) {
  int64_t best = -1;
  for (int64_t f = 0; f < p.size; ++f) {
    if (!p.usable[f]) continue;
    if (is_nan(p.dist[f])) return f;
    if (best < 0 || p.dist[f] < p.dist[best]) best = f;
  }
  return best;
}

// `epa._visible_region`: the seen faces joined to face f through seen faces (and f),
// then the valid faces all of whose neighbours are in it.
template <typename T>
inline void visible_region(Polytope<T>* p, int64_t f) {
  const int64_t size = p->size;
  for (int64_t g = 0; g < size; ++g) p->region[g] = g == f;
  for (bool changed = true; changed;) {
    changed = false;
    for (int64_t g = 0; g < size; ++g) {
      const int32_t* a = &p->adj[3 * g];
      p->next_region[g] =
          p->region[g] || (p->seen[g] && (p->region[a[0]] || p->region[a[1]] || p->region[a[2]]));
    }
    for (int64_t g = 0; g < size; ++g) {
      changed = changed || p->next_region[g] != p->region[g];
      p->region[g] = p->next_region[g];
    }
  }
  for (int64_t g = 0; g < size; ++g) {
    const int32_t* a = &p->adj[3 * g];
    p->next_region[g] =
        p->region[g] || (p->valid[g] && p->region[a[0]] && p->region[a[1]] && p->region[a[2]]);
  }
  for (int64_t g = 0; g < size; ++g) p->region[g] = p->next_region[g];
}

// `epa._grown`: w joined to the horizon of the visible faces (p->region), in place,
// where the step is consistent (one simple horizon cycle of r + 2 edges, room in the
// arrays); false, and p unchanged, where it is not. Every new face and neighbour is
// read from the polytope before the step, as the Python text's scatters do.
template <typename T>
inline bool grown(Polytope<T>* p, int64_t horizon, int32_t ja, int32_t jb, const T* w,
                  const T* pa, const T* pb) {
  const int64_t size = p->size;
  const std::vector<char>& visible = p->region;
  int64_t h = 0, r = 0, n_free = 0;
  for (int64_t g = 0; g < size; ++g) {  // horizon edges, face-major, the first `horizon`
    if (!visible[g]) continue;
    ++r;
    for (int k = 0; k < 3; ++k) {
      if (visible[p->adj[3 * g + k]]) continue;
      if (h < horizon) p->edges[h] = static_cast<int32_t>(3 * g + k);
      ++h;
    }
  }
  for (int64_t g = 0; g < size; ++g) {  // the e-th free slot takes horizon edge e's face
    if (p->valid[g] && !visible[g]) continue;
    if (n_free < horizon) p->slot[n_free] = static_cast<int32_t>(g);
    ++n_free;
  }
  if (!(h <= horizon && h <= n_free && p->nv < size && h == r + 2)) return false;
  for (int64_t v = 0; v < size; ++v) p->starts[v] = p->ends[v] = 0;
  for (int64_t e = 0; e < h; ++e) {
    const int32_t g = p->edges[e] / 3, k = p->edges[e] % 3;
    const int32_t start = p->faces[3 * g + k], end = p->faces[3 * g + (k + 1) % 3];
    const int32_t across = p->adj[3 * g + k];  // the unseen face across the edge
    int32_t back = 0;  // across's edge back to g (the first; 0 if none)
    for (int32_t l = 2; l >= 0; --l) {
      if (p->adj[3 * across + l] == g) back = l;
    }
    p->e_start[e] = start;
    p->e_end[e] = end;
    p->e_across[e] = across;
    p->e_back[e] = back;
    p->starts[start] += 1;
    p->ends[end] += 1;
    p->start_of[start] = static_cast<int32_t>(e);
    p->end_of[end] = static_cast<int32_t>(e);
  }
  for (int64_t e = 0; e < h; ++e) {
    const int32_t start = p->e_start[e], end = p->e_end[e];
    if (!(p->starts[start] == 1 && p->starts[end] == 1 && p->ends[end] == 1)) return false;
  }
  const int32_t nv = static_cast<int32_t>(p->nv);
  for (int64_t g = 0; g < size; ++g) p->valid[g] = p->valid[g] && !visible[g];
  for (int64_t e = 0; e < h; ++e) p->adj[3 * p->e_across[e] + p->e_back[e]] = p->slot[e];
  for (int64_t e = 0; e < h; ++e) {
    const int32_t f = p->slot[e];
    p->faces[3 * f] = p->e_start[e];
    p->faces[3 * f + 1] = p->e_end[e];
    p->faces[3 * f + 2] = nv;
    p->adj[3 * f] = p->e_across[e];
    p->adj[3 * f + 1] = p->slot[p->start_of[p->e_end[e]]];
    p->adj[3 * f + 2] = p->slot[p->end_of[p->e_start[e]]];
    p->valid[f] = true;
  }
  add_vertex(p, ja, jb, w, pa, pb);
  return true;
}

// `epa.step`: one EPA iteration.
template <typename T>
inline void epa_step(const PosedHull<T>& a, const PosedHull<T>& b, const T* c, T tol,
                     const EpaRules<T>& rules, Polytope<T>* p) {
  face_planes(p);
  const int64_t f = nearest_face(*p);
  p->i += 1;
  if (f < 0) {  // no usable face: stop with the polytope as it is
    p->converged = false;
    p->done = true;
    return;
  }
  const T* n = &p->unit[3 * f];
  const T d = p->dist[f];
  int32_t ja, jb;
  T w[3], pa[3], pb[3];
  difference_support(a, b, c, n, &ja, &jb, w, pa, pb);
  const T hw = dot(n, w);
  p->upper = (is_nan(hw) || is_nan(p->upper)) ? std::numeric_limits<T>::quiet_NaN()
                                              : std::min(p->upper, hw);
  const T rel = rules.relative_gap_eps * std::numeric_limits<T>::epsilon();
  p->converged = hw - d <= tol + rel * std::fabs(d);
  bool repeated = false;
  for (int64_t v = 0; v < p->nv; ++v) repeated = repeated || (p->ia[v] == ja && p->ib[v] == jb);
  if (p->converged || repeated) {
    p->done = true;
    return;
  }
  for (int64_t g = 0; g < p->size; ++g) {
    p->seen[g] = p->valid[g] && (dot(&p->unit[3 * g], w) - p->dist[g] > tol);
  }
  visible_region(p, f);
  p->done = !grown(p, rules.horizon, ja, jb, w, pa, pb);
}

// `epa.finish` from the final polytope: the depth (0 where the origin is not inside),
// the nearest face's vertex indices into A and B and barycentric weights, and the
// witness points on A and B (recentred).
template <typename T>
struct Penetration {
  T depth;
  int32_t ia[3], ib[3];
  T lam[3];
  T point_a[3], point_b[3];
};

template <typename T>
inline Penetration<T> epa_finish(Polytope<T>* p) {
  face_planes(p);
  int64_t f = nearest_face(*p);
  const bool any_face = f >= 0;
  if (f < 0) f = 0;  // jnp.argmin of all +inf
  const T* n = &p->unit[3 * f];
  const T d = p->dist[f];
  const int32_t* face = &p->faces[3 * f];
  const T* tri[3] = {&p->verts[3 * face[0]], &p->verts[3 * face[1]], &p->verts[3 * face[2]]};
  T q[3], e1[3], e2[3], x[3];
  for (int k = 0; k < 3; ++k) {
    q[k] = d * n[k];
    e1[k] = tri[1][k] - tri[0][k];
    e2[k] = tri[2][k] - tri[0][k];
  }
  cross(e1, e2, x);
  const T area = dot(n, x);
  Penetration<T> out{};
  for (int s = 0; s < 3; ++s) {
    T u[3], v[3];
    for (int k = 0; k < 3; ++k) {
      u[k] = tri[(s + 1) % 3][k] - q[k];
      v[k] = tri[(s + 2) % 3][k] - q[k];
    }
    cross(u, v, x);
    out.lam[s] = area > 0 ? dot(n, x) / area : T(1) / T(3);
    out.ia[s] = p->ia[face[s]];
    out.ib[s] = p->ib[face[s]];
  }
  T gap[3];
  for (int k = 0; k < 3; ++k) {
    out.point_a[k] = out.lam[0] * p->on_a[3 * face[0] + k] + out.lam[1] * p->on_a[3 * face[1] + k] +
                     out.lam[2] * p->on_a[3 * face[2] + k];
    out.point_b[k] = out.lam[0] * p->on_b[3 * face[0] + k] + out.lam[1] * p->on_b[3 * face[1] + k] +
                     out.lam[2] * p->on_b[3 * face[2] + k];
    gap[k] = out.point_a[k] - out.point_b[k];
  }
  const T gg = dot(gap, gap);
  const bool inside = any_face && d > 0 && gg > 0;
  out.depth = inside ? std::sqrt(gg) : T(0);
  return out;
}

}  // namespace internal

// A GJK query's result as a signed one: its distance, bound, convergence and face.
template <typename T>
inline SignedResult<T> as_signed(const QueryResult<T>& gjk) {
  SignedResult<T> out{};
  out.signed_distance = gjk.distance;
  out.lower_bound = gjk.lower_bound;
  out.converged = gjk.converged;
  for (int k = 0; k < 4; ++k) {
    out.ia[k] = gjk.ia[k];
    out.ib[k] = gjk.ib[k];
    out.lam[k] = gjk.lam[k];
  }
  return out;
}

// Result of a query that did not run (`need` false): `skipped_query`'s (+inf).
template <typename T>
inline SignedResult<T> skipped_signed() {
  return as_signed(skipped_query<T>());
}

// Result of a query with a non-finite posed vertex or an invalid collider index:
// `uncertain_query`'s (NaN, not converged).
template <typename T>
inline SignedResult<T> uncertain_signed() {
  return as_signed(uncertain_query<T>());
}

// One query: `signed_distance.signed_distance(pose_points(A), pose_points(B),
// iterations=rules.iterations, epa_iterations=epa.iterations)` with the face that
// gives its value: GJK's distance where its certified lower bound is > 0 (that bound
// itself where GJK did not converge, never more than the true distance), else minus
// EPA's depth where GJK found the origin inside, else 0 (NaN for a non-finite
// distance). `poly` is scratch of epa_size(epa.iterations) slots.
template <typename T>
inline SignedResult<T> signed_query(const PosedHull<T>& a, const ColliderInfo<T>& info_a,
                                    const PosedHull<T>& b, const ColliderInfo<T>& info_b,
                                    const Rules<T>& rules, const EpaRules<T>& epa,
                                    Polytope<T>* poly) {
  T c[3], tol;
  if (!internal::frame(a, info_a, b, info_b, rules.tolerance_eps, c, &tol)) {
    return uncertain_signed<T>();
  }
  internal::State<T> st;
  internal::init(a, info_a, b, info_b, c, &st);
  while (st.i < rules.iterations && !st.done) {
    internal::step(a, b, c, tol, rules.relative_gap_eps, &st);
  }
  QueryResult<T> gjk;
  internal::finish(st, &gjk);
  SignedResult<T> out = as_signed(gjk);
  if (gjk.lower_bound > 0) {  // apart: certified; unconverged, the certified bound
    if (!gjk.converged) out.signed_distance = gjk.lower_bound;
    return out;
  }
  out.converged = false;
  if (!st.overlap) {  // GJK stopped short of the origin: 0 (NaN for non-finite input)
    out.signed_distance = std::isfinite(gjk.distance) ? T(0) : std::numeric_limits<T>::quiet_NaN();
    return out;
  }
  internal::seed(a, b, c, st, epa, poly);
  while (poly->i < epa.iterations && !poly->done) internal::epa_step(a, b, c, tol, epa, poly);
  const internal::Penetration<T> pen = internal::epa_finish(poly);
  out.signed_distance = -pen.depth;
  out.converged = poly->converged;
  for (int k = 0; k < 3; ++k) {
    out.ia[k] = pen.ia[k];
    out.ib[k] = pen.ib[k];
    out.lam[k] = pen.lam[k];
  }
  out.ia[3] = out.ib[3] = 0;
  out.lam[3] = T(0);
  return out;
}

}  // namespace dlgjk

#endif  // DLGJK_JAX_GEOMETRY_NATIVE_EPA_MATH_H_
