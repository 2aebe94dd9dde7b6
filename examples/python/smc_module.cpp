// The Python module `smc` (pybind11 + numpy; docs/python.md): the library's components alone,
// with numpy arrays in and out. Batched calls run one C++ loop with the GIL released; each
// element is computed by the same library function a C++ caller would use, so the numbers
// are the C++ numbers.
#include <smc/smc.hpp>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <array>
#include <cstdint>
#include <fstream>
#include <stdexcept>
#include <string>
#include <utility>

namespace py = pybind11;

namespace {

using farray = py::array_t<float, py::array::c_style | py::array::forcecast>;
using uarray = py::array_t<std::uint32_t, py::array::c_style | py::array::forcecast>;

// The number of rows of an array of shape (..., width); a ValueError otherwise.
std::size_t rows_of(const py::array& a, py::ssize_t width, const char* what) {
  if (a.ndim() < 1 || a.shape(a.ndim() - 1) != width)
    throw py::value_error(std::string(what) + ": the last axis must have length " +
                          std::to_string(width));
  return std::size_t(a.size() / width);
}

// A new array of the leading shape of `like` with a last axis of `width` (width 0: no last
// axis).
template <typename T = float>
py::array_t<T, py::array::c_style | py::array::forcecast> shaped_like(const py::array& like,
                                                                      py::ssize_t width) {
  std::vector<py::ssize_t> shape(like.shape(), like.shape() + like.ndim() - 1);
  if (width > 0) shape.push_back(width);
  return py::array_t<T, py::array::c_style | py::array::forcecast>(shape);
}

// Random numbers must lie in [0, 1) (NaN included in the refusal).
void require_unit_interval(const farray& u, const char* what) {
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
void put3(float* out, const glm::vec3& v) {
  out[0] = v.x;
  out[1] = v.y;
  out[2] = v.z;
}

using tree = smc::partial_sum_tree<float, 8, 4>;
using cache = smc::directional_cache<glm::vec3>;

void bind_directions(py::module_& m) {
  m.def(
      "direction_to_st",
      [](farray w) {
        return map_rows<3, 2>(w, "w", [](const float* a, float* st) {
          const glm::vec2 r = smc::direction_to_st({a[0], a[1], a[2]});
          st[0] = r.x;
          st[1] = r.y;
        });
      },
      py::arg("w"), "Directions (..., 3) -> (s, t) (..., 2); normalises, zero or NaN -> (0, 0.5).");
  m.def(
      "st_to_direction",
      [](farray st) {
        return map_rows<2, 3>(st, "st", [](const float* a, float* w) {
          put3(w, smc::st_to_direction({a[0], a[1]}));
        });
      },
      py::arg("st"), "(s, t) (..., 2) -> unit directions (..., 3) (the equal-area map).");
}

void bind_tree(py::module_& m) {
  py::class_<tree>(m, "PartialSumTree",
                   "Tree of partial sums (fanout 8, buckets of 4): sample i with probability "
                   "v_i / sum(v) in O(log N); exact (every positive leaf can be drawn).")
      .def(py::init([](std::uint32_t n) {
             if (n < 1) throw py::value_error("PartialSumTree: n must be >= 1");
             return tree(n);
           }),
           py::arg("n"))
      .def_property_readonly("size", &tree::size)
      .def_property_readonly("total", &tree::total)
      .def(
          "set",
          [](tree& t, uarray index, farray value) {
            if (index.size() != value.size())
              throw py::value_error("PartialSumTree.set: index and value differ in size");
            const std::uint32_t* i = index.data();
            const float* v = value.data();
            for (py::ssize_t k = 0; k < index.size(); ++k) {
              if (!(i[k] < t.size()))
                throw py::index_error("PartialSumTree.set: index out of range");
              if (!(v[k] >= 0.0f) || !std::isfinite(v[k]))
                throw py::value_error("PartialSumTree.set: values must be finite and >= 0");
            }
            without_gil([&] {
              for (py::ssize_t k = 0; k < index.size(); ++k) t.set_deferred(i[k], v[k]);
              t.flush();
            });
          },
          py::arg("index"), py::arg("value"),
          "Sets leaves index[k] = value[k] (one flush for the batch: the same tree as one set() "
          "per value).")
      .def(
          "values",
          [](const tree& t) {
            farray out(py::ssize_t(t.size()));
            for (std::uint32_t i = 0; i < t.size(); ++i) out.mutable_data()[i] = t.leaf(i);
            return out;
          },
          "A copy of the leaf values.")
      .def(
          "probability",
          [](const tree& t, uarray index) {
            farray out(index.request().shape);
            const std::uint32_t* i = index.data();
            for (py::ssize_t k = 0; k < index.size(); ++k)
              if (!(i[k] < t.size()))
                throw py::index_error("PartialSumTree.probability: index out of range");
            float* o = out.mutable_data();
            without_gil([&] {
              for (py::ssize_t k = 0; k < index.size(); ++k) o[k] = t.probability(i[k]);
            });
            return out;
          },
          py::arg("index"), "The probability that sample() draws each index.")
      .def(
          "sample",
          [](const tree& t, farray u) {
            require_unit_interval(u, "PartialSumTree.sample");
            const float* x = u.data();
            uarray leaf(u.request().shape);
            farray p(u.request().shape);
            std::uint32_t* l = leaf.mutable_data();
            float* q = p.mutable_data();
            without_gil([&] {
              for (py::ssize_t k = 0; k < u.size(); ++k) {
                const auto r = t.sample(x[k]);
                l[k] = r.leaf;
                q[k] = r.probability;
              }
            });
            return py::make_tuple(leaf, p);
          },
          py::arg("u"), "Draws a leaf per u in [0, 1): (leaves, their probabilities).");
}

// How many of f(0), ..., f(n - 1) are true, called in order without the GIL.
template <typename F>
std::size_t count_true(std::size_t n, F&& f) {
  std::size_t count = 0;
  without_gil([&] {
    for (std::size_t i = 0; i < n; ++i) count += f(i) ? 1 : 0;
  });
  return count;
}

// A float vec3 from row i of an (n, 3) array.
glm::vec3 row3(const float* a, std::size_t i) { return {a[3 * i], a[3 * i + 1], a[3 * i + 2]}; }

// An (H, W) array of value(k) over a leaf's cells (row t, column s).
template <typename T, typename F>
py::array_t<T> per_cell(const cache& c, F&& value) {
  py::array_t<T> out({py::ssize_t(c.shape().height), py::ssize_t(c.shape().width)});
  T* o = out.mutable_data();
  for (std::uint32_t k = 0; k < c.cells(); ++k) o[k] = value(k);
  return out;
}

void bind_directional_cache(py::module_& m) {
  py::class_<cache>(m, "DirectionalCache",
                    "One leaf's directional cache (paper section 4.1): a W x H bilinear B-spline "
                    "grid g~ of RGB radiance, its PDF tree q_k and record counters.")
      .def(py::init([](std::uint32_t width, std::uint32_t height) {
             if (width < 1 || height < 1)
               throw py::value_error("DirectionalCache: width and height must be >= 1");
             return cache(smc::grid_shape{width, height});
           }),
           py::arg("width") = 2, py::arg("height") = 1)
      .def_property_readonly(
          "shape", [](const cache& c) { return py::make_tuple(c.shape().width, c.shape().height); })
      .def_property_readonly("cells", &cache::cells)
      .def_property_readonly("mean",
                             [](const cache& c) {
                               const glm::vec3 g = c.mean();
                               return py::make_tuple(g.x, g.y, g.z);
                             })
      .def_property_readonly("rejected_records", &cache::rejected_records)
      .def_property_readonly("uses_uniform_pdf", &cache::uses_uniform_pdf)
      .def(
          "record",
          [](cache& c, farray w, farray L) {
            const std::size_t n = rows_of(w, 3, "w");
            if (rows_of(L, 3, "L") != n) throw py::value_error("record: w and L differ in length");
            const float* wd = w.data();
            const float* Ld = L.data();
            return count_true(n, [&](std::size_t i) { return c.record(row3(wd, i), row3(Ld, i)); });
          },
          py::arg("w"), py::arg("L"),
          "Records radiance L (n, 3) arriving from directions w (n, 3), in order; returns how "
          "many were accepted (NaN/Inf radiance and zero directions are rejected and counted).")
      .def(
          "sample",
          [](const cache& c, farray u) {
            const std::size_t n = rows_of(u, 3, "u");
            require_unit_interval(u, "DirectionalCache.sample");
            const float* ud = u.data();
            farray w = shaped_like(u, 3), p = shaped_like(u, 0);
            uarray cell = shaped_like<std::uint32_t>(u, 0);
            float* wo = w.mutable_data();
            float* po = p.mutable_data();
            std::uint32_t* co = cell.mutable_data();
            without_gil([&] {
              for (std::size_t i = 0; i < n; ++i) {
                const auto s = c.sample(row3(ud, i));
                put3(wo + 3 * i, s.direction);
                po[i] = s.pdf;
                co[i] = s.cell;
              }
            });
            return py::make_tuple(w, p, cell);
          },
          py::arg("u"), "Draws directions from u (n, 3) in [0, 1): (directions, pdf, cell).")
      .def(
          "pdf",
          [](const cache& c, farray w) {
            return map_rows<3, 0>(w, "w", [&c](const float* a, float* p) {
              *p = c.pdf({a[0], a[1], a[2]});
            });
          },
          py::arg("w"), "The density sample() draws each direction with (per steradian).")
      .def(
          "radiance",
          [](const cache& c, farray w, const std::string& order) {
            if (order != "linear" && order != "constant")
              throw py::value_error("radiance: order must be 'linear' or 'constant'");
            const bool linear = order == "linear";
            return map_rows<3, 3>(w, "w", [&c, linear](const float* a, float* g) {
              const glm::vec3 d{a[0], a[1], a[2]};
              put3(g, linear ? c.cached_radiance<smc::cv_order::linear>(d)
                             : c.cached_radiance<smc::cv_order::constant>(d));
            });
          },
          py::arg("w"), py::arg("order") = "linear",
          "The cached radiance g~ in each direction: bilinear ('linear', the paper's) or the "
          "cell's coefficient ('constant').")
      .def(
          "coefficients",
          [](const cache& c) {
            farray out(
                {py::ssize_t(c.shape().height), py::ssize_t(c.shape().width), py::ssize_t(3)});
            float* o = out.mutable_data();
            for (std::uint32_t k = 0; k < c.cells(); ++k) put3(o + 3 * k, c.coefficient(k));
            return out;
          },
          "A copy of the coefficients, (H, W, 3): row t, column s.")
      .def(
          "pdf_coefficients",
          [](const cache& c) {
            return per_cell<float>(c, [&c](std::uint32_t k) { return c.pdf_coefficient(k); });
          },
          "A copy of the PDF weights q_k, (H, W).")
      .def(
          "counters",
          [](const cache& c) {
            return per_cell<std::uint32_t>(c, [&c](std::uint32_t k) { return c.counter(k); });
          },
          "A copy of the per-cell record counters, (H, W).")
      .def("refine", &cache::refine, "Doubles the grid in both directions (each cell in four).");
}

using radiance = smc::radiance_cache<glm::vec3>;

glm::vec3 vec3_of(const std::array<float, 3>& a) { return {a[0], a[1], a[2]}; }

void bind_radiance_cache(py::module_& m) {
  py::class_<radiance>(m, "RadianceCache",
                       "The 5D radiance cache (paper section 4): an octree over the bounds whose "
                       "leaves are directional caches, refined as records arrive.")
      .def(py::init([](std::array<float, 3> lower, std::array<float, 3> upper, double threshold,
                       std::uint32_t max_depth, std::uint32_t max_directional_depth,
                       double memory_budget_mb) {
             smc::radiance_cache_config c;
             c.bounds = smc::aabb{vec3_of(lower), vec3_of(upper)};
             c.threshold = threshold;
             c.max_depth = max_depth;
             c.max_directional_depth = max_directional_depth;
             if (!(memory_budget_mb > 0.0 && memory_budget_mb < 1e9))
               throw py::value_error("RadianceCache: memory_budget_mb must be in (0, 1e9)");
             c.memory_budget = std::size_t(memory_budget_mb * 1048576.0);
             return radiance(c);  // validates the configuration (ValueError naming the field)
           }),
           py::arg("lower") = std::array<float, 3>{-1.0f, -1.0f, -1.0f},
           py::arg("upper") = std::array<float, 3>{1.0f, 1.0f, 1.0f}, py::arg("threshold") = 128.0,
           py::arg("max_depth") = 4u, py::arg("max_directional_depth") = 3u,
           py::arg("memory_budget_mb") = 1024.0)
      .def(
          "record",
          [](radiance& c, farray x, farray w, farray L) {
            const std::size_t n = rows_of(x, 3, "x");
            if (rows_of(w, 3, "w") != n || rows_of(L, 3, "L") != n)
              throw py::value_error("record: x, w and L differ in length");
            const float* xd = x.data();
            const float* wd = w.data();
            const float* Ld = L.data();
            return count_true(n, [&](std::size_t i) {
              return c.record<smc::cv_order::linear>(row3(xd, i), row3(wd, i), row3(Ld, i));
            });
          },
          py::arg("x"), py::arg("w"), py::arg("L"),
          "Records radiance L arriving at points x from directions w (each (n, 3)), in order and "
          "at once (immediate learning, splits included); returns how many were accepted.")
      .def(
          "leaf_at",
          [](const radiance& c, farray x) {
            const std::size_t n = rows_of(x, 3, "x");
            uarray out = shaped_like<std::uint32_t>(x, 0);
            const float* xd = x.data();
            std::uint32_t* o = out.mutable_data();
            without_gil([&] {
              for (std::size_t i = 0; i < n; ++i) o[i] = c.leaf_at(row3(xd, i));
            });
            return out;
          },
          py::arg("x"),
          "The octree node of the leaf containing each point (clamped into the bounds).")
      .def(
          "leaf",
          [](const radiance& c, std::uint32_t node) {
            if (!(node < c.tree().node_count() && c.is_leaf(node)))
              throw py::index_error("RadianceCache.leaf: not a leaf node");
            return cache(c.leaf(node));
          },
          py::arg("node"), "A copy of a leaf's directional cache (a DirectionalCache).")
      .def("stats",
           [](const radiance& c) {
             const smc::radiance_cache_stats s = c.stats();
             const std::pair<const char*, std::uint64_t> fields[] = {
                 {"depth", s.depth},
                 {"nodes", s.nodes},
                 {"leaves", s.leaves},
                 {"cells", s.cells},
                 {"bytes", s.bytes},
                 {"records", s.records},
                 {"splits", s.splits},
                 {"refused_depth", s.refused_depth},
                 {"refused_budget", s.refused_budget},
                 {"rejected_records", s.rejected_records},
                 {"stale_records", s.stale_records},
                 {"outside_points", s.outside_points},
                 {"stages", s.stages}};
             py::dict d;
             for (const auto& f : fields) d[f.first] = f.second;
             return d;
           })
      .def(
          "save",
          [](const radiance& c, const std::string& path) {
            std::ofstream out(path, std::ios::binary);
            if (!out) throw py::value_error("RadianceCache.save: cannot open " + path);
            smc::save(c, out);
            if (!out) throw py::value_error("RadianceCache.save: writing " + path + " failed");
          },
          py::arg("path"), "Writes the cache (docs/robustness.md: the file format).")
      .def_static(
          "load",
          [](const std::string& path, double memory_limit_mb) {
            std::ifstream in(path, std::ios::binary);
            if (!in) throw py::value_error("RadianceCache.load: cannot open " + path);
            return smc::load<glm::vec3>(in, std::size_t(memory_limit_mb * 1048576.0));
          },
          py::arg("path"), py::arg("memory_limit_mb") = 1024.0,
          "Reads a saved cache; a corrupt or hostile file raises ValueError with the library's "
          "message.");
}

}  // namespace

PYBIND11_MODULE(smc, m) {
  m.doc() =
      "smc-radiance-cache from Python: the sequential Monte Carlo radiance cache's components "
      "(docs/python.md).";
  bind_directions(m);
  bind_tree(m);
  bind_directional_cache(m);
  bind_radiance_cache(m);
  // the library's errors as Python's: a bad configuration or a corrupt file is a ValueError
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const smc::serialize_error& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    }
  });
}
