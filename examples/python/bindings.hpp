// What the Python module's translation units share (docs/python.md, "Conventions"): the numpy
// helpers of every batched call, and the radiance cache as Python holds it.
#pragma once

#include <smc/smc.hpp>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <atomic>
#include <cstdint>
#include <mutex>
#include <shared_mutex>
#include <string>
#include <utility>
#include <vector>

namespace smc_python {

namespace py = pybind11;

using farray = py::array_t<float, py::array::c_style | py::array::forcecast>;
using uarray = py::array_t<std::uint32_t, py::array::c_style | py::array::forcecast>;
using radiance = smc::radiance_cache<glm::vec3>;

// The number of rows of an array of shape (..., width); a ValueError otherwise.
inline std::size_t rows_of(const py::array& a, py::ssize_t width, const char* what) {
  if (a.ndim() < 1 || a.shape(a.ndim() - 1) != width)
    throw py::value_error(std::string(what) + ": the last axis must have length " +
                          std::to_string(width));
  return std::size_t(a.size() / width);
}

// The leading shape of an (..., width) array: all axes but the last.
inline std::vector<py::ssize_t> lead_of(const py::array& a) {
  return std::vector<py::ssize_t>(a.shape(), a.shape() + a.ndim() - 1);
}

// Requires a to be of shape lead + (width,); a ValueError with `message` otherwise.
inline void require_rows(const py::array& a, py::ssize_t width,
                         const std::vector<py::ssize_t>& lead, const char* message) {
  if (!(a.ndim() >= 1 && a.shape(a.ndim() - 1) == width && lead_of(a) == lead))
    throw py::value_error(message);
}

// A new array of the leading shape of `like` with a last axis of `width` (width 0: no last
// axis).
template <typename T = float>
py::array_t<T, py::array::c_style | py::array::forcecast> shaped_like(const py::array& like,
                                                                      py::ssize_t width) {
  std::vector<py::ssize_t> shape = lead_of(like);
  if (width > 0) shape.push_back(width);
  return py::array_t<T, py::array::c_style | py::array::forcecast>(shape);
}

// Random numbers must lie in [0, 1) (NaN included in the refusal).
inline void require_unit_interval(const farray& u, const char* what) {
  const float* x = u.data();
  for (py::ssize_t k = 0; k < u.size(); ++k)
    if (!(x[k] >= 0.0f && x[k] < 1.0f))
      throw py::value_error(std::string(what) + ": u must be in [0, 1)");
}

template <typename F>
void without_gil(F&& f) {
  py::gil_scoped_release release;
  f();
}

// A new array of f applied to each row of `in` (last axis In) into rows of Out floats (Out 0:
// one float each, no last axis), in one loop without the GIL.
template <py::ssize_t In, py::ssize_t Out, typename F>
farray map_rows(const farray& in, const char* what, F&& f) {
  const std::size_t n = rows_of(in, In, what);
  farray out = shaped_like(in, Out);
  const float* src = in.data();
  float* dst = out.mutable_data();
  constexpr std::size_t step = Out > 0 ? std::size_t(Out) : 1;
  without_gil([&] {
    for (std::size_t i = 0; i < n; ++i) f(src + std::size_t(In) * i, dst + step * i);
  });
  return out;
}

inline void put3(float* out, const glm::vec3& v) {
  out[0] = v.x;
  out[1] = v.y;
  out[2] = v.z;
}
// A float vec3 from row i of an (n, 3) array.
inline glm::vec3 row3(const float* a, std::size_t i) {
  return {a[3 * i], a[3 * i + 1], a[3 * i + 2]};
}

// The radiance cache as Python holds it: queries (which release the GIL) share the lock,
// records, merges and anything else that changes the cache take it alone, so Python threads
// can never query a cache while it changes (the C++ rule of recorder.hpp, enforced).
struct shared_cache {
  explicit shared_cache(radiance c) : cache(std::move(c)) {}
  radiance cache;
  mutable std::shared_mutex lock;
  std::atomic<std::uint64_t> next_key{0};  // StagedRecorder's automatic path keys

  // f() without the GIL, holding the lock shared (reading) or alone (changing).
  template <typename F>
  void read(F&& f) const {
    without_gil([&] {
      std::shared_lock<std::shared_mutex> hold(lock);
      f();
    });
  }
  template <typename F>
  void change(F&& f) {
    without_gil([&] {
      std::unique_lock<std::shared_mutex> hold(lock);
      f();
    });
  }
};

void bind_estimators(py::module_& m);

}  // namespace smc_python
