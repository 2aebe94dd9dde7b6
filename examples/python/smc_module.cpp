// The Python module `smc` (pybind11 + numpy; docs/python.md): the library's components alone,
// with numpy arrays in and out. Batched calls run one C++ loop with the GIL released; each
// element is computed by the same library function a C++ caller would use, so the numbers
// are the C++ numbers.
#include "bindings.hpp"

#include <pybind11/stl.h>

#include <array>
#include <cstdint>
#include <fstream>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>

namespace {

using namespace smc_python;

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

// How many of f(0), ..., f(n - 1) are true, called in order inside run(loop) (without the
// GIL, or under a cache's lock).
template <typename F, typename Run>
std::size_t count_true(std::size_t n, F&& f, Run&& run) {
  std::size_t count = 0;
  run([&] {
    for (std::size_t i = 0; i < n; ++i) count += f(i) ? 1 : 0;
  });
  return count;
}
template <typename F>
std::size_t count_true(std::size_t n, F&& f) {
  return count_true(n, std::forward<F>(f), [](auto&& loop) { without_gil(loop); });
}

// An (H, W) array of value(k) over a leaf's cells (row t, column s).
template <typename T, typename F>
py::array_t<T> per_cell(const cache& c, F&& value) {
  py::array_t<T> out({py::ssize_t(c.shape().height), py::ssize_t(c.shape().width)});
  T* o = out.mutable_data();
  for (std::uint32_t k = 0; k < c.cells(); ++k) o[k] = value(k);
  return out;
}

// The vertex policy's uses by name (vertex_policy.hpp).
const char* use_name(smc::vertex_use u) {
  switch (u) {
    case smc::vertex_use::cache:
      return "cache";
    case smc::vertex_use::lobe_sampling:
      return "lobe_sampling";
    case smc::vertex_use::plain:
      return "plain";
    case smc::vertex_use::blend:
      return "blend";
  }
  return "cache";
}

// The leaf pictures of smc-inspect as data: f(s, t) at the centres of a width x height
// lat-long raster (s across, t down), in rows of Out floats (Out 0: one float).
template <py::ssize_t Out, typename F>
farray lat_long(std::uint32_t width, std::uint32_t height, F&& f) {
  if (width < 1 || height < 1 || width > 16384 || height > 16384)
    throw py::value_error("image: width and height must be in [1, 16384]");
  std::vector<py::ssize_t> shape{py::ssize_t(height), py::ssize_t(width)};
  if (Out > 0) shape.push_back(Out);
  farray out(shape);
  float* o = out.mutable_data();
  constexpr std::size_t step = Out > 0 ? std::size_t(Out) : 1;
  without_gil([&] {
    for (std::uint32_t j = 0; j < height; ++j)
      for (std::uint32_t i = 0; i < width; ++i)
        f(glm::vec2{(float(i) + 0.5f) / float(width), (float(j) + 0.5f) / float(height)},
          o + step * (std::size_t(j) * width + i));
  });
  return out;
}

void bind_leaf_views(py::class_<cache>& c) {
  c.def(
       "radiance_image",
       [](const cache& l, std::uint32_t width, std::uint32_t height) {
         return lat_long<3>(width, height,
                            [&l](glm::vec2 st, float* g) { put3(g, l.cached_radiance_at(st)); });
       },
       py::arg("width") = 256, py::arg("height") = 128,
       "g~ on a lat-long raster (height, width, 3): s across, t down (smc-inspect's _g.png).")
      .def(
          "pdf_image",
          [](const cache& l, std::uint32_t width, std::uint32_t height) {
            return lat_long<0>(width, height, [&l](glm::vec2 st, float* p) {
              *p = l.pdf(smc::st_to_direction(st)) * smc::four_pi;
            });
          },
          py::arg("width") = 256, py::arg("height") = 128,
          "p(w)*4pi on the same raster (height, width); 1 is uniform (smc-inspect's _pdf.png).")
      .def_property_readonly(
          "policy",
          [](const cache& l) {
            py::dict d;
            d["use"] = use_name(l.choice().use);
            d["beta"] = l.choice().beta;
            d["count"] = l.policy().count();
            return d;
          },
          "The leaf's vertex-policy choice (vertex_policy.hpp): use, beta and the estimates it "
          "learned from.");
}

void bind_directional_cache(py::module_& m) {
  py::class_<cache> cls(m, "DirectionalCache",
                        "One leaf's directional cache (paper section 4.1): a W x H bilinear "
                        "B-spline grid g~ of RGB radiance, its PDF tree q_k and record counters.");
  cls.def(py::init([](std::uint32_t width, std::uint32_t height) {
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
  bind_leaf_views(cls);
}

glm::vec3 vec3_of(const std::array<float, 3>& a) { return {a[0], a[1], a[2]}; }

std::unique_ptr<shared_cache> cache_of(std::array<float, 3> lower, std::array<float, 3> upper,
                                       double threshold, std::uint32_t max_depth,
                                       std::uint32_t max_directional_depth, double memory_budget_mb,
                                       bool policy, bool harmonics) {
  smc::radiance_cache_config c;
  c.bounds = smc::aabb{vec3_of(lower), vec3_of(upper)};
  c.threshold = threshold;
  c.max_depth = max_depth;
  c.max_directional_depth = max_directional_depth;
  if (!(memory_budget_mb > 0.0 && memory_budget_mb < 1e9))
    throw py::value_error("RadianceCache: memory_budget_mb must be in (0, 1e9)");
  c.memory_budget = std::size_t(memory_budget_mb * 1048576.0);
  c.policy.enabled = policy;
  c.harmonics = harmonics;
  return std::make_unique<shared_cache>(radiance(c));  // validates (ValueError naming the field)
}

void bind_radiance_cache(py::module_& m) {
  py::class_<shared_cache>(m, "RadianceCache",
                           "The 5D radiance cache (paper section 4): an octree over the bounds "
                           "whose leaves are directional caches, refined as records arrive. "
                           "Thread-safe from Python: queries share it, changes take it alone.")
      .def(py::init(&cache_of), py::arg("lower") = std::array<float, 3>{-1.0f, -1.0f, -1.0f},
           py::arg("upper") = std::array<float, 3>{1.0f, 1.0f, 1.0f}, py::arg("threshold") = 128.0,
           py::arg("max_depth") = 4u, py::arg("max_directional_depth") = 3u,
           py::arg("memory_budget_mb") = 1024.0, py::arg("policy") = true,
           py::arg("harmonics") = false)
      .def_property_readonly("bounds",
                             [](const shared_cache& s) {
                               const smc::aabb& b = s.cache.config().bounds;
                               return py::make_tuple(
                                   py::make_tuple(b.lower.x, b.lower.y, b.lower.z),
                                   py::make_tuple(b.upper.x, b.upper.y, b.upper.z));
                             })
      .def(
          "record",
          [](shared_cache& s, farray x, farray w, farray L) {
            const std::size_t n = rows_of(x, 3, "x");
            if (rows_of(w, 3, "w") != n || rows_of(L, 3, "L") != n)
              throw py::value_error("record: x, w and L differ in length");
            const float* xd = x.data();
            const float* wd = w.data();
            const float* Ld = L.data();
            return count_true(
                n,
                [&](std::size_t i) {
                  return s.cache.record<smc::cv_order::linear>(row3(xd, i), row3(wd, i),
                                                               row3(Ld, i));
                },
                [&](auto&& loop) { s.change(loop); });
          },
          py::arg("x"), py::arg("w"), py::arg("L"),
          "Records radiance L arriving at points x from directions w (each (n, 3)), in order and "
          "at once (immediate learning, splits included); returns how many were accepted.")
      .def(
          "leaf_at",
          [](const shared_cache& s, farray x) {
            const std::size_t n = rows_of(x, 3, "x");
            uarray out = shaped_like<std::uint32_t>(x, 0);
            const float* xd = x.data();
            std::uint32_t* o = out.mutable_data();
            s.read([&] {
              for (std::size_t i = 0; i < n; ++i) o[i] = s.cache.leaf_at(row3(xd, i));
            });
            return out;
          },
          py::arg("x"),
          "The octree node of the leaf containing each point (clamped into the bounds).")
      .def(
          "leaf",
          [](const shared_cache& s, std::uint32_t node) {
            std::optional<cache> copy;
            s.read([&] {
              if (node < s.cache.tree().node_count() && s.cache.is_leaf(node))
                copy.emplace(s.cache.leaf(node));
            });
            if (!copy) throw py::index_error("RadianceCache.leaf: not a leaf node");
            return std::move(*copy);
          },
          py::arg("node"), "A copy of a leaf's directional cache (a DirectionalCache).")
      .def(
          "depth",
          [](const shared_cache& s, std::uint32_t node) {
            std::optional<std::uint32_t> depth;
            s.read([&] {
              if (node < s.cache.tree().node_count()) depth = s.cache.tree().depth(node);
            });
            if (!depth) throw py::index_error("RadianceCache.depth: no such node");
            return *depth;
          },
          py::arg("node"), "A node's octree depth.")
      .def(
          "slice",
          [](const shared_cache& s, const std::string& axis, float value, std::uint32_t size) {
            if (axis != "x" && axis != "y" && axis != "z")
              throw py::value_error("RadianceCache.slice: axis must be 'x', 'y' or 'z'");
            if (size < 1 || size > 16384)
              throw py::value_error("RadianceCache.slice: size must be in [1, 16384]");
            const int a = axis[0] - 'x', ua = (a + 1) % 3, va = (a + 2) % 3;
            uarray leaf({py::ssize_t(size), py::ssize_t(size)}),
                depth({py::ssize_t(size), py::ssize_t(size)});
            std::uint32_t* lo = leaf.mutable_data();
            std::uint32_t* dp = depth.mutable_data();
            s.read([&] {
              const smc::aabb& b = s.cache.config().bounds;
              for (std::uint32_t j = 0; j < size; ++j)
                for (std::uint32_t i = 0; i < size; ++i) {
                  glm::vec3 q;
                  q[a] = value;
                  q[ua] = b.lower[ua] + (float(i) + 0.5f) / float(size) * b.extent()[ua];
                  q[va] = b.upper[va] - (float(j) + 0.5f) / float(size) * b.extent()[va];
                  const std::size_t k = std::size_t(j) * size + i;
                  lo[k] = s.cache.leaf_at(q);
                  dp[k] = s.cache.tree().depth(lo[k]);
                }
            });
            py::dict d;
            d["leaf"] = leaf;
            d["depth"] = depth;
            return d;
          },
          py::arg("axis") = "z", py::arg("value") = 0.0f, py::arg("size") = 256,
          "The octree cut by the plane axis = value on a size x size raster (the next axis "
          "across, the one after it up; smc-inspect's _slice.png): {'leaf': node ids, 'depth': "
          "their depths}.")
      .def("stats",
           [](const shared_cache& s) {
             smc::radiance_cache_stats st;
             s.read([&] { st = s.cache.stats(); });
             const std::pair<const char*, std::uint64_t> fields[] = {
                 {"depth", st.depth},
                 {"nodes", st.nodes},
                 {"leaves", st.leaves},
                 {"cells", st.cells},
                 {"bytes", st.bytes},
                 {"records", st.records},
                 {"splits", st.splits},
                 {"refused_depth", st.refused_depth},
                 {"refused_budget", st.refused_budget},
                 {"rejected_records", st.rejected_records},
                 {"stale_records", st.stale_records},
                 {"outside_points", st.outside_points},
                 {"stages", st.stages}};
             py::dict d;
             for (const auto& f : fields) d[f.first] = f.second;
             return d;
           })
      .def(
          "save",
          [](const shared_cache& s, const std::string& path) {
            std::ofstream out(path, std::ios::binary);
            if (!out) throw py::value_error("RadianceCache.save: cannot open " + path);
            s.read([&] { smc::save(s.cache, out); });
            if (!out) throw py::value_error("RadianceCache.save: writing " + path + " failed");
          },
          py::arg("path"), "Writes the cache (docs/robustness.md: the file format).")
      .def_static(
          "load",
          [](const std::string& path, double memory_limit_mb) {
            std::ifstream in(path, std::ios::binary);
            if (!in) throw py::value_error("RadianceCache.load: cannot open " + path);
            return std::make_unique<shared_cache>(
                smc::load<glm::vec3>(in, std::size_t(memory_limit_mb * 1048576.0)));
          },
          py::arg("path"), py::arg("memory_limit_mb") = 1024.0,
          "Reads a saved cache; a corrupt or hostile file raises ValueError with the library's "
          "message.");
}

// pcg32 numbers in C order, as a C++ program draws them (random.hpp).
void bind_random(py::module_& m) {
  m.def(
      "uniform",
      [](std::vector<py::ssize_t> shape, std::uint64_t seed, std::uint64_t stream) {
        farray out(shape);
        float* o = out.mutable_data();
        const py::ssize_t n = out.size();
        without_gil([&] {
          smc::pcg32 rng(seed, stream);
          for (py::ssize_t k = 0; k < n; ++k) o[k] = rng.next_float();
        });
        return out;
      },
      py::arg("shape"), py::arg("seed") = 0, py::arg("stream") = 0,
      "Uniform float32 numbers in [0, 1) of the given shape, filled in C order from "
      "smc::pcg32(seed, stream).next_float(): the same numbers a C++ program draws.");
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
  bind_random(m);
  bind_estimators(m);
  // the library's errors as Python's: a bad configuration or a corrupt file is a ValueError
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const smc::serialize_error& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    }
  });
}
