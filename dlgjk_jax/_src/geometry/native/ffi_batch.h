// Batch axes of XLA FFI operands under `jax.vmap(..., vmap_method="expand_dims")`,
// shared by the handlers of gjk_posed.cc and pair_bounds.cc: each operand's batch axis
// has either the full size or 1, which broadcasts; and the worker-thread count.
#ifndef DLGJK_JAX_GEOMETRY_NATIVE_FFI_BATCH_H_
#define DLGJK_JAX_GEOMETRY_NATIVE_FFI_BATCH_H_

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <initializer_list>
#include <string>
#include <system_error>
#include <thread>
#include <vector>

#include "xla/ffi/api/ffi.h"

namespace dlgjk {

namespace ffi = xla::ffi;

// Element strides of one operand's batch axes (0 where it broadcasts).
struct Batched {
  std::vector<int64_t> stride;
};

// Checks an operand of shape (B'..., base...) against the batch shape and returns its
// batch strides; `base` are the operand's trailing dimensions (-1: any size >= 1,
// -2: any size >= 0; returned in `sizes`).
inline ffi::Error batch_strides(const char* who, const char* name,
                                ffi::AnyBuffer::Dimensions dims,
                                const std::vector<int64_t>& batch, std::vector<int64_t> base,
                                Batched* out, std::vector<int64_t>* sizes = nullptr) {
  const size_t nb = batch.size();
  if (dims.size() != nb + base.size()) {
    return ffi::Error::InvalidArgument(std::string(who) + ": " + name + " has rank " +
                                       std::to_string(dims.size()) + ", expected " +
                                       std::to_string(nb + base.size()));
  }
  int64_t size = 1;
  for (size_t k = 0; k < base.size(); ++k) {
    int64_t d = dims[nb + k];
    if ((base[k] >= 0 && d != base[k]) || (base[k] == -1 && d < 1) || d < 0) {
      return ffi::Error::InvalidArgument(std::string(who) + ": " + name +
                                         " has a wrong trailing dimension");
    }
    if (sizes != nullptr) sizes->push_back(d);
    size *= d;
  }
  out->stride.assign(nb, 0);
  for (size_t k = nb; k-- > 0;) {
    if (dims[k] != batch[k] && dims[k] != 1) {
      return ffi::Error::InvalidArgument(std::string(who) + ": " + name +
                                         " does not broadcast to the batch shape");
    }
    out->stride[k] = dims[k] == 1 ? 0 : size;
    size *= dims[k];
  }
  return ffi::Error::Success();
}

// One operand to check against the batch shape: its name, dimensions, trailing
// dimensions (as `batch_strides` takes them) and where its strides go.
struct Operand {
  const char* name;
  ffi::AnyBuffer::Dimensions dims;
  std::vector<int64_t> base;
  Batched* op;
};

// `batch_strides` of every operand, in order; the first failure is returned.
inline ffi::Error check_operands(const char* who, const std::vector<int64_t>& batch,
                                 std::initializer_list<Operand> operands) {
  for (const auto& o : operands) {
    ffi::Error err = batch_strides(who, o.name, o.dims, batch, o.base, o.op);
    if (err.failure()) return err;
  }
  return ffi::Error::Success();
}

inline int64_t offset(const Batched& op, const std::vector<int64_t>& batch, int64_t b) {
  int64_t off = 0;
  for (size_t k = batch.size(); k-- > 0;) {
    off += (b % batch[k]) * op.stride[k];
    b /= batch[k];
  }
  return off;
}

// T = DLGJK_THREADS if that environment variable is an integer >= 1, else
// std::thread::hardware_concurrency(); at most one thread per `chunk` units of work.
inline int thread_count(int64_t queries, int64_t chunk) {
  int64_t threads = std::max(1u, std::thread::hardware_concurrency());
  if (const char* env = std::getenv("DLGJK_THREADS")) {
    char* end = nullptr;
    long value = std::strtol(env, &end, 10);
    if (end != env && *end == '\0' && value >= 1) threads = value;
  }
  return static_cast<int>(std::max<int64_t>(1, std::min(threads, queries / chunk)));
}

// Runs `work` on `n_threads` threads: the calling one and n_threads - 1 std::threads
// started for this call (fewer if the system refuses more: those started share the
// work), and returns when all are done. `work` takes its units from a shared counter.
template <typename Work>
inline void run_parallel(int n_threads, Work& work) {
  std::vector<std::thread> helpers;
  for (int k = 1; k < n_threads; ++k) {
    try {
      helpers.emplace_back(work);
    } catch (const std::system_error&) {
      break;
    }
  }
  work();
  for (auto& h : helpers) h.join();
}

}  // namespace dlgjk

#endif  // DLGJK_JAX_GEOMETRY_NATIVE_FFI_BATCH_H_
