// The renderer's settings in one table: each entry's name (smc-render's --name, smc-equal-time's
// name=value), the field it sets, its accepted values, its help text. Both front ends are
// generated from it: add_options() makes CLI11 options, apply_setting() takes a key=value string.
// resolve() makes every automatic choice for a scene and checks the combinations (the
// integrator's rules: integrator::resolve).
#pragma once

#include "setting.hpp"

#include <CLI/CLI.hpp>

#include <stdexcept>
#include <string>
#include <vector>

namespace render {

// The table, in smc-render's --help order.
inline const std::vector<setting>& settings_table() {
  using namespace detail;
  using S = render_settings;
  using E = estimator_kind;
  using strategy_name = std::optional<std::string>;
  static const auto strategies = [] {
    std::vector<std::pair<std::string, strategy_name>> v;
    for (const char* n : {"mc", "is0_cv0", "is0_cv1", "is0_cv2", "is1_cv0", "is1_cv1", "is1_cv2"})
      v.emplace_back(n, n);
    v.emplace_back("auto", std::nullopt);
    return v;
  }();
  static const std::vector<setting> table = {
      choice<strategy_name>(
          "strategy", [](S& s) -> strategy_name& { return s.strategy; }, strategies,
          "mc (= is0_cv0) or is{0,1}_cv{0,1,2} (bdpt: mc, the default)", "is0_cv2"),
      choice<E>(
          "estimator", [](S& s) -> E& { return s.options.integrator.kind; },
          {{"free-flight", E::free_flight},
           {"ray-march", E::ray_march},
           {"ray-cv", E::ray_cv},
           {"bdpt", E::bdpt}},
          "free-flight | ray-march | ray-cv | bdpt (bidirectional, no cache)", "free-flight"),
      choice<std::optional<E>>(
          "deep-estimator", [](S& s) -> std::optional<E>& { return s.options.integrator.deep; },
          {{"auto", std::nullopt}, {"ray-cv", E::ray_cv}, {"free-flight", E::free_flight}},
          "ray-cv: the estimator below the camera segment, ray-cv | free-flight (default "
          "auto: free-flight in a voxel medium, ray-cv otherwise)",
          "ray-cv"),
      number<float>(
          "step", [](S& s) -> float& { return s.options.integrator.optical_step; }, 1e-3f, 10.0f,
          "ray-march optical step", "0.5"),
      number<int>(
          "knots", [](S& s) -> int& { return s.options.integrator.knots; }, 0, 8,
          "ray-cv: G' through this many knots along the ray (0: piecewise constant on the "
          "octree nodes of --ray-cv-level)",
          "2"),
      number<int>(
          "deep-knots", [](S& s) -> int& { return s.options.integrator.deep_knots; }, 0, 8,
          "ray-cv: knots of the segments below the camera's (0: as --knots)", "3"),
      auto_number<int>(
          "ray-cv-level",
          [](S& s) -> std::optional<int>& { return s.options.integrator.ray_cv_level; }, 0, 12,
          false, -1, "ray-cv: the octree level G' reads (-1 or auto: the leaves)", "2"),
      choice<std::optional<splitting_kind>>(
          "splitting",
          [](S& s) -> std::optional<splitting_kind>& { return s.options.integrator.splitting; },
          {{"auto", std::nullopt},
           {"roulette", splitting_kind::roulette},
           {"efficiency", splitting_kind::efficiency}},
          "ray-cv continuations: roulette (s = W) | efficiency (EARS-style, from the "
          "leaves' residual moments and each pixel's variance and cost); default auto: "
          "roulette, raced against efficiency in a timed render's tuning window",
          "efficiency"),
      auto_number<float>(
          "camera-split",
          [](S& s) -> std::optional<float>& { return s.options.integrator.camera_split; }, 0.0f,
          8.0f, true, 0.0f,
          "roulette: s = this x W on the camera segment (splitting above 1/W; default "
          "0 or auto: 5 in a medium alone, 2 with surfaces)",
          "1"),
      number<float>(
          "window-low", [](S& s) -> float& { return s.options.integrator.window_low; }, 0.0f, 1e30f,
          "roulette: below this throughput (x 1/camera split) a segment's continuations "
          "are rouletted up to it (0: never)",
          "0.25"),
      number<float>(
          "window-high", [](S& s) -> float& { return s.options.integrator.window_high; }, 1e-6f,
          std::numeric_limits<float>::infinity(),
          "roulette: above this throughput (x 1/camera split) a segment's continuations "
          "are split down to it (inf: never)",
          "inf"),
      auto_number<int>(
          "cache-bounces",
          [](S& s) -> std::optional<int>& { return s.options.integrator.cache_bounces; }, 1,
          1000000, false, 0,
          "free flight: read and record the cache at vertices of fewer scattering events "
          "before them, plain MC deeper (default 0 or auto: 1 under a ray-cv camera segment "
          "with free flight below, else no limit)",
          "2"),
      number<int>(
          "max-bounces", [](S& s) -> int& { return s.options.integrator.max_bounces; }, 0,
          std::numeric_limits<int>::max(),
          "cut paths after this many scattering events (1: single scattering; default: "
          "no cut)",
          "1"),
      number<float>(
          "s-max", [](S& s) -> float& { return s.options.integrator.s_max; }, 1e-3f, 8.0f,
          "efficiency: the largest s", "2"),
      number<float>(
          "defensive", [](S& s) -> float& { return s.options.integrator.defensive; }, 0.0f, 1.0f,
          "is1 mixture weight of phase sampling", "0.2"),
      number<float>(
          "surface-defensive",
          [](S& s) -> float& { return s.options.integrator.surface_defensive; }, 0.0f, 1.0f,
          "is1 mixture weight of cosine sampling at surface vertices", "0.5"),
      auto_flag(
          "phase-aware",
          [](S& s) -> std::optional<bool>& { return s.options.integrator.phase_aware; },
          "control variates and is1 sampling that follow the phase function (--phase-method; "
          "default: on iff the medium is anisotropic)",
          "the paper's control variate and sampling"),
      choice<smc::phase_method>(
          "phase-method",
          [](S& s) -> smc::phase_method& { return s.options.integrator.phase_method; },
          {{"harmonic", smc::phase_method::harmonic}, {"product", smc::phase_method::product}},
          "phase-aware: harmonic (spherical harmonics convolved with the phase, O(1) per vertex) | "
          "product (cell-constant c_k x phase(w_k), q_k x phase(w_k) sampling, O(cells))",
          "product"),
      choice<bool>(
          "policy", [](S& s) -> bool& { return s.options.cache.policy.enabled; },
          {{"on", true}, {"off", false}},
          "the vertex policy: each leaf learns whether its in-scatter vertices use the cache, "
          "sample the phase function or are plain MC, and its control variate's weight beta "
          "(off: the strategy everywhere)",
          "off"),
      number<double>(
          "pilot", [](S& s) -> double& { return s.options.pilot; }, 0.0, 0.5,
          "with --time and a cache: the share of the time a pilot against plain MC and the "
          "estimator without the cache takes before the most efficient goes on (0: no pilot)",
          "0"),
      choice<bool>(
          "tuning", [](S& s) -> bool& { return s.options.tuning; }, {{"on", true}, {"off", false}},
          "with --time and a cache (if the pilot keeps it): a tuning window (from 10 % of the "
          "time, 2 % of it in trial passes outside the image) races the automatic camera split, "
          "deep estimator and splitting against the other values; the most efficient goes on",
          "off"),
      [] {  // the vertex policy's uses besides the cache
        setting e;
        e.name = "policy-uses";
        e.values = "all | beta | no-plain | no-lobe";
        e.help =
            "the vertex policy's uses: all (cache, lobe sampling, plain), beta (the cache with "
            "its learned beta only), no-plain, no-lobe";
        e.type = "TEXT in " + e.values;
        e.example = "beta";
        e.set = [](S& s, const std::string& v) {
          auto& p = s.options.cache.policy;
          if (v == "all" || v == "beta" || v == "no-plain" || v == "no-lobe") {
            p.lobe_sampling = v == "all" || v == "no-plain";
            p.plain = v == "all" || v == "no-lobe";
          } else {
            throw std::invalid_argument(
                "policy-uses: expected all | beta | no-plain | no-lobe, got '" + v + "'");
          }
        };
        e.get = [](const S& s) {
          const auto& p = s.options.cache.policy;
          return std::string(p.lobe_sampling ? (p.plain ? "all" : "no-plain")
                                             : (p.plain ? "no-lobe" : "beta"));
        };
        return e;
      }(),
      number<float>(
          "policy-blend", [](S& s) -> float& { return s.options.cache.policy.blend; }, 0.0f, 0.99f,
          "the vertex policy: the mixture weight epsilon of its blend use (the cache's mixture "
          "with this larger epsilon; 0: no blend)",
          "0"),
      number<float>(
          "policy-hysteresis", [](S& s) -> float& { return s.options.cache.policy.hysteresis; },
          0.0f, 100.0f, "the vertex policy: a switch must be (1 + this) times as efficient", "0.5"),
      number<std::uint32_t>(
          "policy-window", [](S& s) -> std::uint32_t& { return s.options.cache.policy.window; }, 1u,
          1u << 30, "the vertex policy: estimates its means average over", "4096"),
      choice<bool>(
          "policy-beta", [](S& s) -> bool& { return s.options.cache.policy.learn_beta; },
          {{"learn", true}, {"one", false}},
          "the vertex policy's control weight beta: learn (per leaf) | one (the strategy's)",
          "one"),
      flag(
          "nee", [](S& s) -> bool& { return s.options.integrator.nee; },
          "next-event estimation of the emitters (MIS, balance heuristic); free-flight and "
          "ray-cv"),
      number<double>(
          "threshold", [](S& s) -> double& { return s.options.cache.threshold; }, 1.0, 1e12,
          "refinement criterion T (mean record counter)", "256"),
      number<std::uint32_t>(
          "max-depth", [](S& s) -> std::uint32_t& { return s.options.cache.max_depth; }, 0u, 12u,
          "octree depth bound", "8"),
      number<std::uint32_t>(
          "max-directional-depth",
          [](S& s) -> std::uint32_t& { return s.options.cache.max_directional_depth; }, 0u, 12u,
          "depth after which splits are spatial only (directional resolution capped at "
          "2^(d+1) x 2^d)",
          "12"),
      [] {                        // the cache's byte budget, set in MiB
        const double most = 1e9;  // MiB: keeps the byte count finite
        setting e;
        e.name = "budget-mb";
        e.values = range_text(0.0, most, true);
        e.help = "cache memory budget in MiB";
        e.type = "FLOAT in " + e.values;
        e.example = "64";
        e.set = [most](S& s, const std::string& v) {
          const double mb = parse_in("budget-mb", v, 0.0, most, true);
          s.options.cache.memory_budget = std::size_t(mb * 1024.0 * 1024.0);
        };
        e.get = [](const S& s) {
          return format_number(double(s.options.cache.memory_budget) / (1024.0 * 1024.0));
        };
        return e;
      }(),
      choice<learning_mode>(
          "learning", [](S& s) -> learning_mode& { return s.options.learning; },
          {{"staged", learning_mode::staged}, {"immediate", learning_mode::immediate}},
          "staged (any thread count, reproducible) | immediate (paper-exact, 1 thread)",
          "immediate"),
      number<int>(
          "stage-spp", [](S& s) -> int& { return s.options.stage_spp; }, 1, 1 << 20,
          "passes per learning stage", "4"),
  };
  return table;
}

// The entry named name, or nullptr.
inline const setting* find_setting(const std::string& name) {
  for (const setting& e : settings_table())
    if (e.name == name) return &e;
  return nullptr;
}

// Every entry's name and accepted values, one per line (smc-equal-time's help).
inline std::string settings_summary() {
  std::string out;
  for (const setting& e : settings_table()) out += "  " + e.name + "=" + e.values + "\n";
  return out;
}

// Applies "key=value" (std::invalid_argument for an unknown key or an invalid value).
inline void apply_setting(render_settings& s, const std::string& item) {
  const auto eq = item.find('=');
  if (eq == std::string::npos)
    throw std::invalid_argument("expected key=value, got '" + item + "'");
  const std::string key = item.substr(0, eq);
  const setting* e = find_setting(key);
  if (!e) {
    std::string names;
    for (const setting& x : settings_table()) names += (names.empty() ? "" : ", ") + x.name;
    throw std::invalid_argument("unknown setting '" + key + "' (known: " + names + ")");
  }
  e->set(s, item.substr(eq + 1));
}

// Adds every entry as an option of app (--name VALUE, or flags) that sets s when parsed.
inline void add_options(CLI::App& app, render_settings& s) {
  for (const setting& e : settings_table()) {
    const setting* p = &e;  // the table is static
    auto set = [p, &s](const std::string& v) {
      try {
        p->set(s, v);
      } catch (const std::invalid_argument& x) {
        throw CLI::ValidationError("--" + std::string(x.what()));
      }
    };
    if (e.kind == setting::form::value) {
      app.add_option_function<std::string>("--" + e.name, set, e.help)->type_name(e.type);
      continue;
    }
    auto* on = app.add_flag_callback(
        "--" + e.name, [set] { set("1"); }, e.help);
    if (e.kind == setting::form::flag_pair)
      app.add_flag_callback(
             "--no-" + e.name, [set] { set("0"); }, e.help_off)
          ->excludes(on);
  }
}

// The options with every automatic choice made for scene: the strategy (mc under bdpt) and
// the integrator's (integrator::resolve); std::invalid_argument for a combination it refuses.
inline render_options resolve(const world& scene, const render_settings& s) {
  render_options o = s.options;
  o.asked = s.options.integrator;
  if (s.strategy)
    o.strategy = *s.strategy;
  else if (o.integrator.kind == estimator_kind::bdpt)
    o.strategy = "mc";
  const bool known = smc::dispatch_strategy(o.strategy.c_str(), [&](auto strategy) {
    o.integrator = integrator<decltype(strategy)>::resolve(scene, o.integrator);
  });
  if (!known) throw std::invalid_argument("unknown strategy '" + o.strategy + "'");
  return o;
}

}  // namespace render
