// Forward kinematics of one configuration of a link tree, the maths of
// dlgjk_jax._src.robots.kinematics.link_frames (see link_poses.cc for the tables and the
// rules): shared by the XLA FFI handler of link_poses.cc and the direct entry of
// direct.cc.
#ifndef DLGJK_JAX_GEOMETRY_NATIVE_KINEMATICS_MATH_H_
#define DLGJK_JAX_GEOMETRY_NATIVE_KINEMATICS_MATH_H_

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace dlgjk {

// out = a @ b for 3 x 4 affine transforms (row-major, the bottom row implied).
template <typename T>
void compose(const T* a, const T* b, T* out) {
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 4; ++j) {
      T sum = a[4 * i] * b[j] + a[4 * i + 1] * b[4 + j] + a[4 * i + 2] * b[8 + j];
      out[4 * i + j] = j == 3 ? sum + a[4 * i + 3] : sum;
    }
  }
}

// The 3 x 4 motion of one joint at value v (joint_motion in kinematics.py).
// `m` is the link's motion row: axis (3), scale, offset, K^2 (9).
template <typename T>
void joint_motion(const T* m, bool prismatic, T v, T* out) {
  const T* axis = m;
  const T* kk = m + 5;
  if (prismatic) {
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) out[4 * i + j] = i == j ? T(1) : T(0);
      out[4 * i + 3] = v * axis[i];
    }
    return;
  }
  const T x = axis[0], y = axis[1], z = axis[2];
  const T k[9] = {T(0), -z, y, z, T(0), -x, -y, x, T(0)};
  const T s = std::sin(v), c = T(1) - std::cos(v);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      out[4 * i + j] = ((i == j ? T(1) : T(0)) + s * k[3 * i + j]) + c * kk[3 * i + j];
    }
    out[4 * i + 3] = T(0);
  }
}

// Every link's 3 x 4 frame, into `frames` (L, 3, 4), for joint values `q` and the
// (L, 4) links, (L, 2, 3, 4) transforms and (L, 14) motion tables of link_poses.cc
// (already checked: parents before children, joints in range).
template <typename T>
void tree_frames(const T* q, const int32_t* links, const T* transforms, const T* motion,
                 int64_t n_links, T* frames) {
  for (int64_t i = 0; i < n_links; ++i) {
    const int32_t parent = links[4 * i], joint = links[4 * i + 1], flags = links[4 * i + 3];
    const T* origin = transforms + 24 * i;
    const T* post = origin + 12;
    T* frame = frames + 12 * i;
    T tmp[12], local[12];
    if (parent < 0) {
      std::copy(origin, origin + 12, frame);
    } else if (flags & 1) {
      compose(frames + 12 * parent, origin, frame);
    } else {
      std::copy(frames + 12 * parent, frames + 12 * parent + 12, frame);
    }
    if (joint >= 0) {
      const T* m = motion + 14 * i;
      joint_motion(m, links[4 * i + 2] != 0, m[3] * q[joint] + m[4], local);
      if (flags & 2) {
        compose(local, post, tmp);
        std::copy(tmp, tmp + 12, local);
      }
      compose(frame, local, tmp);
      std::copy(tmp, tmp + 12, frame);
    } else if (flags & 2) {
      compose(frame, post, tmp);
      std::copy(tmp, tmp + 12, frame);
    }
  }
}

}  // namespace dlgjk

#endif  // DLGJK_JAX_GEOMETRY_NATIVE_KINEMATICS_MATH_H_
