// The Python module's estimators (docs/python.md, "API"): the phase functions, the
// in-scatter and ray-marching step estimators of every strategy by name, batched (begin for
// arrays, finish for an array of radiance), and the recorders (immediate, staged with merge).
// Each batch is one C++ loop without the GIL calling the estimator a C++ caller would call per
// element, in order, so the numbers are the C++ numbers for the same inputs.
#include "bindings.hpp"

#include <pybind11/stl.h>

#include <algorithm>
#include <atomic>
#include <memory>
#include <optional>
#include <string>
#include <variant>
#include <vector>

namespace smc_python {

namespace {

using spectrum = glm::vec3;

// ---- phase functions (phase.hpp) ----

using any_phase = std::variant<smc::isotropic_phase, smc::henyey_greenstein,
                               smc::double_henyey_greenstein, smc::tabulated_phase>;

struct phase {
  any_phase p;
  std::string name;
};

void bind_phases(py::module_& m) {
  py::class_<phase>(m, "Phase",
                    "A phase function Phi(w_o, w_i) (phase.hpp), w_o pointing back along the "
                    "travel direction. Made by the factories isotropic(), henyey_greenstein(g), "
                    "double_henyey_greenstein(g1, g2, w) and tabulated(values).")
      .def_static(
          "isotropic",
          [] {
            return phase{smc::isotropic_phase{}, "isotropic"};
          },
          "1/(4 pi).")
      .def_static(
          "henyey_greenstein",
          [](float g) {
            if (!std::isfinite(g))
              throw py::value_error("Phase.henyey_greenstein: g must be finite");
            return phase{smc::henyey_greenstein(g), "henyey_greenstein"};
          },
          py::arg("g"), "Henyey-Greenstein of mean cosine g (clamped into its valid range).")
      .def_static(
          "double_henyey_greenstein",
          [](float g1, float g2, float w) {
            if (!std::isfinite(g1) || !std::isfinite(g2) || !(w >= 0.0f && w <= 1.0f))
              throw py::value_error(
                  "Phase.double_henyey_greenstein: g1 and g2 must be finite, w in [0, 1]");
            return phase{smc::double_henyey_greenstein(g1, g2, w), "double_henyey_greenstein"};
          },
          py::arg("g1"), py::arg("g2"), py::arg("w"), "w HG(g1) + (1 - w) HG(g2).")
      .def_static(
          "tabulated",
          [](std::vector<float> values) {
            try {
              return phase{smc::tabulated_phase(std::move(values)), "tabulated"};
            } catch (const std::invalid_argument& e) {
              throw py::value_error(e.what());
            }
          },
          py::arg("values"),
          "phi(mu) at evenly spaced mu = cos(angle to the travel direction) from -1 to 1, linear "
          "in between, normalised.")
      .def_readonly("name", &phase::name)
      .def("__repr__", [](const phase& p) { return "smc.Phase." + p.name; })
      .def(
          "eval",
          [](const phase& p, farray wo, farray wi) {
            const std::size_t n = rows_of(wo, 3, "wo");
            if (rows_of(wi, 3, "wi") != n)
              throw py::value_error("eval: wo and wi differ in length");
            farray out = shaped_like(wo, 0);
            const float* a = wo.data();
            const float* b = wi.data();
            float* o = out.mutable_data();
            without_gil([&] {
              std::visit(
                  [&](const auto& f) {
                    for (std::size_t i = 0; i < n; ++i)
                      o[i] =
                          f.eval(smc::safe_normalize(row3(a, i)), smc::safe_normalize(row3(b, i)));
                  },
                  p.p);
            });
            return out;
          },
          py::arg("wo"), py::arg("wi"), "Phi(w_o, w_i) per steradian (it is also the pdf).")
      .def(
          "sample",
          [](const phase& p, farray wo, farray u) {
            const std::size_t n = rows_of(wo, 3, "wo");
            if (rows_of(u, 2, "u") != n) throw py::value_error("sample: wo and u differ in length");
            require_unit_interval(u, "Phase.sample");
            farray wi = shaped_like(wo, 3), pdf = shaped_like(wo, 0);
            const float* a = wo.data();
            const float* r = u.data();
            float* w = wi.mutable_data();
            float* q = pdf.mutable_data();
            without_gil([&] {
              std::visit(
                  [&](const auto& f) {
                    for (std::size_t i = 0; i < n; ++i) {
                      const smc::phase_sample s =
                          f.sample(smc::safe_normalize(row3(a, i)), {r[2 * i], r[2 * i + 1]});
                      put3(w + 3 * i, s.direction);
                      q[i] = s.pdf;
                    }
                  },
                  p.p);
            });
            return py::make_tuple(wi, pdf);
          },
          py::arg("wo"), py::arg("u"), "Draws w_i for u (..., 2) in [0, 1): (w_i, pdf).");
}

// ---- the six strategies (strategy.hpp) ----

template <template <typename> class E>
using six = std::variant<E<smc::is0_cv0>, E<smc::is0_cv1>, E<smc::is0_cv2>, E<smc::is1_cv0>,
                         E<smc::is1_cv1>, E<smc::is1_cv2>>;
template <typename S>
using inscatter = smc::inscatter_estimator<S, spectrum>;
template <typename S>
using step = smc::step_estimator<S, spectrum>;

// The strategies' names (strategy.hpp), in the order of `six`.
const char* const strategy_names[] = {smc::is0_cv0::name(), smc::is0_cv1::name(),
                                      smc::is0_cv2::name(), smc::is1_cv0::name(),
                                      smc::is1_cv1::name(), smc::is1_cv2::name()};

// An estimator of one strategy, chosen by name, over a Python cache.
template <template <typename> class E>
struct estimator {
  shared_cache* owner;
  std::string strategy;
  std::optional<six<E>> est;
};

// The estimator of `name` made by make(Strategy{}); a ValueError naming the strategies if
// unknown.
template <template <typename> class E, typename Make>
std::unique_ptr<estimator<E>> estimator_of(shared_cache& c, const std::string& name, Make&& make) {
  auto e = std::make_unique<estimator<E>>();
  e->owner = &c;
  const bool known = smc::dispatch_strategy(name.c_str(), [&](auto s) {
    using S = decltype(s);
    e->est.emplace(std::in_place_type<E<S>>, make(s));
    e->strategy = S::name();
  });
  if (!known) {
    std::string all = "mc";
    for (const char* n : strategy_names) all += std::string(", ") + n;
    throw py::value_error("unknown strategy '" + name + "' (" + all + ")");
  }
  return e;
}

// ---- batches: the estimators' samples, kept in C++ ----

template <typename Sample>
struct batch {
  std::vector<Sample> s;
  std::vector<py::ssize_t> lead;  // the leading shape of the inputs
  const void* maker;              // the estimator that began it
  bool recorded = false;          // finished into a recorder (a second time would record twice)
};

// A read-only numpy view of one member of every sample (width 0: a float, else a vec3), of the
// batch's leading shape, whose base keeps the batch alive: no copy.
template <typename Sample, typename Member>
py::array view_of(py::object self, Member Sample::*member) {
  const batch<Sample>& b = self.cast<const batch<Sample>&>();
  constexpr py::ssize_t width = std::is_same_v<Member, float> ? 0 : 3;
  std::vector<py::ssize_t> shape = b.lead;
  if (width) shape.push_back(width);
  if (b.s.empty()) {
    py::array_t<float> none(shape);
    none.attr("setflags")(py::arg("write") = false);
    return std::move(none);
  }
  std::vector<py::ssize_t> strides(shape.size());
  py::ssize_t stride = py::ssize_t(sizeof(Sample));
  if (width) strides.back() = py::ssize_t(sizeof(float));
  for (std::size_t k = b.lead.size(); k-- > 0;) {
    strides[k] = stride;
    stride *= b.lead[k];
  }
  const float* first = reinterpret_cast<const float*>(&(b.s.front().*member));
  py::array a(py::dtype::of<float>(), shape, strides, first, self);
  a.attr("setflags")(py::arg("write") = false);
  return a;
}

// A new array of pred(sample) per sample, of the batch's leading shape.
template <typename Sample, typename Pred>
py::array_t<bool> flags_of(const batch<Sample>& b, Pred&& pred) {
  py::array_t<bool> out(b.lead);
  bool* o = out.mutable_data();
  for (std::size_t i = 0; i < b.s.size(); ++i) o[i] = pred(b.s[i]);
  return out;
}

template <typename Sample>
void bind_batch_common(py::class_<batch<Sample>>& c) {
  c.def("__len__", [](const batch<Sample>& b) { return b.s.size(); })
      .def_property_readonly("shape",
                             [](const batch<Sample>& b) { return py::tuple(py::cast(b.lead)); })
      .def_property_readonly("position",
                             [](py::object self) { return view_of(self, &Sample::position); })
      .def_property_readonly(
          "direction", [](py::object self) { return view_of(self, &Sample::wi); },
          "The directions to trace (a view).")
      .def_property_readonly("pdf", [](py::object self) { return view_of(self, &Sample::pdf); })
      .def_property_readonly("factor",
                             [](py::object self) { return view_of(self, &Sample::factor); })
      .def_property_readonly("G", [](py::object self) { return view_of(self, &Sample::G); })
      .def_property_readonly("reads_cache", [](const batch<Sample>& b) {
        return flags_of(b, [](const Sample& s) { return s.hint.has_value(); });
      });
}

using vertex_batch = batch<smc::vertex_sample<spectrum>>;
using step_batch = batch<smc::step_sample<spectrum>>;

void bind_batches(py::module_& m) {
  py::class_<vertex_batch> v(m, "VertexBatch",
                             "In-scatter samples after InscatterEstimator.begin, kept in C++; "
                             "its arrays are read-only views into it (no copy).");
  bind_batch_common(v);
  v.def_property_readonly("wo", [](py::object self) {
     return view_of(self, &smc::vertex_sample<spectrum>::wo);
   }).def_property_readonly("g", [](py::object self) {
    return view_of(self, &smc::vertex_sample<spectrum>::g);
  });
  py::class_<step_batch> s(m, "StepBatch",
                           "Ray-marching step samples after StepEstimator.begin, kept in C++; "
                           "its arrays are read-only views into it (no copy).");
  bind_batch_common(s);
  s.def_property_readonly(
       "k_t", [](py::object self) { return view_of(self, &smc::step_sample<spectrum>::k_t); })
      .def_property_readonly(
          "k_s", [](py::object self) { return view_of(self, &smc::step_sample<spectrum>::k_s); })
      .def_property_readonly("scattered", [](const step_batch& b) {
        return flags_of(b, [](const smc::step_sample<spectrum>& x) { return x.scattered; });
      });
}

// ---- recorders (recorder.hpp) ----

struct immediate {
  shared_cache* owner;
};

// One staged recorder (one per Python thread) and the explicit path keys it began this stage.
struct staged {
  explicit staged(shared_cache& c) : owner(&c), rec(c.cache) {}
  shared_cache* owner;
  smc::staged_recorder<spectrum> rec;
  std::vector<std::uint64_t> keys;       // explicit keys begun (merge_stage checks them unique)
  std::optional<std::uint64_t> current;  // the path records continue
  std::atomic<bool> busy{false};         // a call is using it (claim)

  // Automatic keys have the top bit set, explicit ones must not: they never meet.
  static constexpr std::uint64_t automatic = std::uint64_t(1) << 63;

  // Element i's path: keys[i] (continuing the current path if equal), or the automatic key
  // first + i (first: a block the call reserved from the cache's one counter, so recorders
  // never share a key).
  void enter(const std::uint64_t* k, std::uint64_t first, std::size_t i) {
    std::uint64_t key;
    if (k) {
      key = k[i];
      if (current && *current == key) return;
      keys.push_back(key);
    } else {
      key = automatic | (first + i);
    }
    rec.begin_path(key);
    current = key;
  }
  void clear() {
    rec.clear();
    keys.clear();
    current.reset();
  }
};

// A recorder's use by one call at a time: a second thread's call on a busy recorder raises
// instead of racing (one recorder per thread, as in C++).
class claim {
 public:
  explicit claim(staged& r) : r_(&r) {
    if (r.busy.exchange(true))
      throw py::value_error("StagedRecorder: in use by another thread (one recorder per thread)");
  }
  claim(const claim&) = delete;
  claim& operator=(const claim&) = delete;
  ~claim() { r_->busy = false; }

 private:
  staged* r_;
};

// The first explicit key begun twice over the recorders (a path key restarted: its records
// would tie in the merge order), if any.
std::optional<std::uint64_t> repeated_key(const std::vector<staged*>& recorders) {
  std::vector<std::uint64_t> all;
  for (const staged* r : recorders) all.insert(all.end(), r->keys.begin(), r->keys.end());
  if (!std::is_sorted(all.begin(), all.end())) std::sort(all.begin(), all.end());
  const auto at = std::adjacent_find(all.begin(), all.end());
  if (at == all.end()) return std::nullopt;
  return *at;
}

void bind_recorders(py::module_& m) {
  py::class_<immediate>(m, "ImmediateRecorder",
                        "Applies every record to the cache at once (the paper's online "
                        "learning; splits included).")
      .def(py::init([](shared_cache& c) { return immediate{&c}; }), py::arg("cache"),
           py::keep_alive<1, 2>());
  py::class_<staged>(m, "StagedRecorder",
                     "Buffers records during a stage while the cache stays fixed; "
                     "merge_stage applies them in key order (with explicit keys the result does "
                     "not depend on how vertices were spread over recorders and threads).")
      .def(py::init([](shared_cache& c) { return std::make_unique<staged>(c); }), py::arg("cache"),
           py::keep_alive<1, 2>())
      .def_property_readonly("records",
                             [](staged& s) {
                               const claim hold(s);
                               return s.rec.records().size();
                             })
      .def_property_readonly("rejected",
                             [](staged& s) {
                               const claim hold(s);
                               return s.rec.rejected();
                             })
      .def_property_readonly("unkeyed",
                             [](staged& s) {
                               const claim hold(s);
                               return s.rec.unkeyed();
                             })
      .def(
          "clear",
          [](staged& r) {
            const claim hold(r);
            r.clear();
          },
          "Drops this stage's records and keys.");
  m.def(
      "merge_stage",
      [](shared_cache& c, std::vector<py::object> objects, unsigned threads) {
        // the objects (held until the end) keep the recorders alive while the GIL is released
        std::vector<staged*> recorders;
        for (const py::object& o : objects) recorders.push_back(&o.cast<staged&>());
        for (std::size_t i = 0; i < recorders.size(); ++i) {
          if (recorders[i]->owner != &c)
            throw py::value_error("merge_stage: a recorder of another cache");
          if (std::find(recorders.begin(), recorders.begin() + i, recorders[i]) !=
              recorders.begin() + i)
            throw py::value_error("merge_stage: a recorder listed twice");
        }
        std::vector<std::unique_ptr<claim>> held;
        for (staged* r : recorders) held.push_back(std::make_unique<claim>(*r));
        if (const auto k = repeated_key(recorders))
          throw py::value_error("merge_stage: path key " + std::to_string(*k) +
                                " was begun twice this stage (keys must be unique per path; "
                                "nothing was applied)");
        std::vector<smc::staged_recorder<spectrum>> buffers;
        buffers.reserve(recorders.size());
        for (staged* r : recorders) buffers.push_back(std::move(r->rec));
        auto give_back = [&] {
          for (std::size_t i = 0; i < recorders.size(); ++i)
            recorders[i]->rec = std::move(buffers[i]);
        };
        smc::stage_summary s;
        try {
          const unsigned tasks = threads < 1 ? 1 : (threads > 64 ? 64 : threads);
          c.change([&] { s = smc::merge_stage(c.cache, buffers, tasks); });
        } catch (...) {
          give_back();
          throw;
        }
        give_back();
        for (staged* r : recorders) r->clear();
        py::dict d;
        d["records"] = s.records;
        d["rejected"] = s.rejected;
        d["stale"] = s.stale;
        d["leaves_touched"] = s.leaves_touched;
        d["unkeyed"] = s.unkeyed;
        d["unhinted"] = s.unhinted;
        return d;
      },
      py::arg("cache"), py::arg("recorders"), py::arg("threads") = 1,  // threads: 1 to 64
      "The stage boundary (recorder.hpp): applies the recorders' records in (key, index) "
      "order, refines, rebuilds the query snapshot and clears them; returns the summary.");
}

// ---- finish: value and record for every sample, in order ----

using keys_array = py::array_t<std::uint64_t, py::array::c_style | py::array::forcecast>;

// Estimates (..., 3) for the traced L of each sample of b, each record going to `recorder`
// (None: the estimate alone), with the lock the recorder needs.
template <template <typename> class E, typename Sample>
farray finish(const estimator<E>& e, batch<Sample>& b, const farray& L, const py::object& recorder,
              const std::optional<keys_array>& keys) {
  if (b.maker != &e) throw py::value_error("finish: a batch this estimator did not begin");
  require_rows(L, 3, b.lead, "finish: L must have the batch's shape plus a last axis of 3");
  if (keys && std::size_t(keys->size()) != b.s.size())
    throw py::value_error("finish: keys and the batch differ in length");
  if (!recorder.is_none() && b.recorded)
    throw py::value_error(
        "finish: this batch was recorded already (recording it again would learn it twice; "
        "recorder=None gives its estimates again)");
  farray out = shaped_like(L, 3);
  const float* l = L.data();
  float* o = out.mutable_data();
  const std::size_t n = b.s.size();
  auto run = [&](auto& rec, auto&& enter) {
    std::visit(
        [&](const auto& est) {
          for (std::size_t i = 0; i < n; ++i) {
            enter(i);
            put3(o + 3 * i, est.finish(b.s[i], row3(l, i), rec));
          }
        },
        *e.est);
  };
  auto none = [](std::size_t) {};
  if (keys && !py::isinstance<staged>(recorder))
    throw py::value_error("finish: keys name paths of a StagedRecorder");
  if (recorder.is_none()) {  // the estimates alone: value() reads the samples, not the cache
    without_gil([&] {
      std::visit(
          [&](const auto& est) {
            for (std::size_t i = 0; i < n; ++i) put3(o + 3 * i, est.value(b.s[i], row3(l, i)));
          },
          *e.est);
    });
  } else if (py::isinstance<immediate>(recorder)) {
    immediate& r = recorder.cast<immediate&>();
    if (r.owner != e.owner) throw py::value_error("finish: a recorder of another cache");
    smc::immediate_recorder<spectrum> rec(r.owner->cache);
    e.owner->change([&] { run(rec, none); });
  } else if (py::isinstance<staged>(recorder)) {
    staged& r = recorder.cast<staged&>();
    if (r.owner != e.owner) throw py::value_error("finish: a recorder of another cache");
    const std::uint64_t* k = keys ? keys->data() : nullptr;
    const std::uint64_t first = k ? 0 : r.owner->next_key.fetch_add(n);
    const claim hold(r);
    e.owner->read([&] { run(r.rec, [&](std::size_t i) { r.enter(k, first, i); }); });
  } else {
    throw py::type_error("finish: recorder must be None, an ImmediateRecorder or a StagedRecorder");
  }
  if (!recorder.is_none()) b.recorded = true;
  return out;
}

// A batch of e's samples begin(estimator, phase, i) for i < n, under the cache's shared lock.
template <typename Sample, template <typename> class E, typename Begin>
std::unique_ptr<batch<Sample>> begin_batch(const estimator<E>& e, const py::array& x, std::size_t n,
                                           const phase& ph, Begin&& begin) {
  auto b = std::make_unique<batch<Sample>>();
  b->lead = lead_of(x);
  b->maker = &e;
  e.owner->read([&] {
    b->s.reserve(n);
    std::visit(
        [&](const auto& est, const auto& f) {
          for (std::size_t i = 0; i < n; ++i) b->s.push_back(begin(est, f, i));
        },
        *e.est, ph.p);
  });
  return b;
}

// Path keys as uint64: integers in [0, 2^63) (floats would be truncated into each other; the
// top bit is the automatic keys').
std::optional<keys_array> keys_of(const py::object& keys) {
  if (keys.is_none()) return std::nullopt;
  const py::array a = py::array::ensure(keys);
  const char kind = a ? a.dtype().kind() : 'O';
  if (kind != 'i' && kind != 'u')
    throw py::value_error("finish: keys must be an integer array (uint64 path keys)");
  if (kind == 'i') {
    const py::array_t<std::int64_t, py::array::c_style | py::array::forcecast> k(a);
    for (py::ssize_t i = 0; i < k.size(); ++i)
      if (k.data()[i] < 0) throw py::value_error("finish: keys must be >= 0");
  }
  keys_array k(a);
  for (py::ssize_t i = 0; i < k.size(); ++i)
    if (k.data()[i] >= staged::automatic) throw py::value_error("finish: keys must be < 2**63");
  return k;
}

// Binds finish(batch, L, recorder=None, keys=None) for the estimator class c.
template <typename Batch, typename Estimator>
void def_finish(py::class_<Estimator>& c, const char* batch_name, const char* doc) {
  c.def(
      "finish",
      [batch_name](const Estimator& e, const py::object& batch, farray L, py::object recorder,
                   py::object keys) {
        if (!py::isinstance<Batch>(batch))
          throw py::type_error(std::string("finish: batch must be a ") + batch_name +
                               " of this estimator's begin");
        return finish(e, batch.cast<Batch&>(), L, recorder, keys_of(keys));
      },
      py::arg("batch"), py::arg("L"), py::arg("recorder") = py::none(),
      py::arg("keys") = py::none(), doc);
}

void bind_inscatter(py::module_& m) {
  using est = estimator<inscatter>;
  py::class_<est> cls(m, "InscatterEstimator",
                      "The in-scatter estimator of eq. 1 (estimator.hpp) for one strategy: begin "
                      "draws w_i and reads G and g from the vertex's leaf, finish returns "
                      "G + (f - g)/p for the traced L and records it.");
  cls.def(py::init([](shared_cache& c, const std::string& strategy, float defensive,
                      bool phase_aware, const std::string& method) {
            if (method != "harmonic" && method != "product")
              throw py::value_error("InscatterEstimator: method must be 'harmonic' or 'product'");
            const auto pm =
                method == "harmonic" ? smc::phase_method::harmonic : smc::phase_method::product;
            return estimator_of<inscatter>(c, strategy, [&](auto s) {
              return inscatter<decltype(s)>(c.cache, defensive, phase_aware, pm);
            });
          }),
          py::arg("cache"), py::arg("strategy") = "is1_cv2",
          py::arg("defensive") = smc::default_defensive, py::arg("phase_aware") = false,
          py::arg("method") = "harmonic", py::keep_alive<1, 2>())
      .def_readonly("strategy", &est::strategy)
      .def_property_readonly("defensive",
                             [](const est& e) {
                               return std::visit([](const auto& x) { return x.defensive(); },
                                                 *e.est);
                             })
      .def(
          "begin",
          [](const est& e, farray x, farray wo, const phase& ph, farray u) {
            const std::size_t n = rows_of(x, 3, "x");
            const char* shapes = "begin: x, wo and u must have the same leading shape";
            require_rows(wo, 3, lead_of(x), shapes);
            require_rows(u, 3, lead_of(x), shapes);
            require_unit_interval(u, "InscatterEstimator.begin");
            const float* xd = x.data();
            const float* wd = wo.data();
            const float* ud = u.data();
            return begin_batch<smc::vertex_sample<spectrum>>(
                e, x, n, ph, [&](const auto& one, const auto& f, std::size_t i) {
                  return one.begin(row3(xd, i), row3(wd, i), f, row3(ud, i));
                });
          },
          py::arg("x"), py::arg("wo"), py::arg("phase"), py::arg("u"), py::keep_alive<0, 1>(),
          "Begins a vertex per row of x (..., 3), w_o (..., 3, toward the previous vertex) and "
          "u (..., 3) in [0, 1): a VertexBatch.");
  def_finish<vertex_batch>(
      cls, "VertexBatch",
      "The estimates (..., 3) for the radiance L (..., 3) traced along batch.direction; each "
      "record goes to the recorder (None: the estimates alone). With a StagedRecorder, vertex i "
      "belongs to path keys[i] (continuing the recorder's current path if equal; None: a new "
      "path per vertex).");
}

void bind_step(py::module_& m) {
  using est = estimator<step>;
  py::class_<est> cls(m, "StepEstimator",
                      "The ray-marching step estimator of eq. 8-9 (estimator.hpp) for one "
                      "strategy: one sample of the virtual domain estimates k_t L_behind + "
                      "k_s L_i.");
  cls.def(py::init([](shared_cache& c, const std::string& strategy, float defensive) {
            return estimator_of<step>(
                c, strategy, [&](auto s) { return step<decltype(s)>(c.cache, defensive); });
          }),
          py::arg("cache"), py::arg("strategy") = "is1_cv2",
          py::arg("defensive") = smc::default_defensive, py::keep_alive<1, 2>())
      .def_readonly("strategy", &est::strategy)
      .def(
          "begin",
          [](const est& e, farray x, farray dir, farray k_t, farray k_s, const phase& ph,
             farray u) {
            const std::size_t n = rows_of(x, 3, "x");
            // k_t and k_s: one per step, or one for all (a scalar)
            auto per_step = [&](const farray& k) {
              return k.size() == 1 ? std::size_t(0) : std::size_t(1);
            };
            const std::size_t st = per_step(k_t), ss = per_step(k_s);
            const char* shapes =
                "begin: x, dir and u must have the same leading shape, k_t and k_s one value per "
                "step or one for all";
            require_rows(dir, 3, lead_of(x), shapes);
            require_rows(u, 4, lead_of(x), shapes);
            if ((st && std::size_t(k_t.size()) != n) || (ss && std::size_t(k_s.size()) != n))
              throw py::value_error(shapes);
            require_unit_interval(u, "StepEstimator.begin");
            const float* kt = k_t.data();
            const float* ks = k_s.data();
            for (std::size_t i = 0; i < n; ++i)
              if (!(kt[st * i] >= 0.0f && ks[ss * i] >= 0.0f && std::isfinite(kt[st * i]) &&
                    std::isfinite(ks[ss * i])))
                throw py::value_error("StepEstimator.begin: k_t and k_s must be finite and >= 0");
            const float* xd = x.data();
            const float* dd = dir.data();
            const float* ud = u.data();
            return begin_batch<smc::step_sample<spectrum>>(
                e, x, n, ph, [&](const auto& one, const auto& f, std::size_t i) {
                  const float* r = ud + 4 * i;
                  return one.begin(row3(xd, i), row3(dd, i), kt[st * i], ks[ss * i], f,
                                   glm::vec4(r[0], r[1], r[2], r[3]));
                });
          },
          py::arg("x"), py::arg("dir"), py::arg("k_t"), py::arg("k_s"), py::arg("phase"),
          py::arg("u"), py::keep_alive<0, 1>(),
          "Begins a step per row of x (..., 3), the ray direction (..., 3), k_t and k_s (...) "
          "and u (..., 4) in [0, 1) (u[..., 0] picks the branch): a StepBatch.");
  def_finish<step_batch>(cls, "StepBatch",
                         "The estimates for L traced along batch.direction (behind the step where "
                         "not scattered); records as InscatterEstimator.finish.");
}

}  // namespace

void bind_estimators(py::module_& m) {
  py::list names;
  for (const char* n : strategy_names) names.append(n);
  m.attr("STRATEGIES") = py::tuple(names);
  bind_phases(m);
  bind_batches(m);
  bind_recorders(m);
  bind_inscatter(m);
  bind_step(m);
}

}  // namespace smc_python
