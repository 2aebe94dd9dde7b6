// The renderer's settings table (settings.hpp): both front ends (CLI11 options and key=value)
// set the same field for every entry and refuse the same values, and resolve() makes the
// automatic choices the integrator makes.
#include "renderer.hpp"
#include "scene_file.hpp"
#include "settings.hpp"

#include <catch2/catch.hpp>

#include <algorithm>
#include <limits>
#include <string>
#include <vector>

using namespace render;

namespace {

// Every entry's value, in the table's order.
std::vector<std::string> snapshot(const render_settings& s) {
  std::vector<std::string> v;
  for (const setting& e : settings_table()) v.push_back(e.get(s));
  return v;
}

render_settings from_cli(const std::vector<std::string>& args) {
  render_settings s;
  CLI::App app;
  add_options(app, s);
  std::vector<std::string> reversed(args.rbegin(), args.rend());  // CLI11's order
  app.parse(reversed);
  return s;
}

// The command line that sets e to v.
std::vector<std::string> cli_args(const setting& e, const std::string& v) {
  if (e.kind == setting::form::value) return {"--" + e.name, v};
  if (v == "1") return {"--" + e.name};
  if (v == "0" && e.kind == setting::form::flag_pair) return {"--no-" + e.name};
  return {};
}

}  // namespace

TEST_CASE("settings: every entry sets its field alike from both front ends", "[settings]") {
  const render_settings defaults;
  const auto base = snapshot(defaults);
  std::vector<std::string> names;
  for (const setting& e : settings_table()) {
    INFO(e.name << " = " << e.example);
    CHECK(std::find(names.begin(), names.end(), e.name) == names.end());  // one spelling each
    names.push_back(e.name);
    render_settings a = defaults;
    apply_setting(a, e.name + "=" + e.example);
    const render_settings b = from_cli(cli_args(e, e.example));
    const auto va = snapshot(a), vb = snapshot(b);
    CHECK(va == vb);
    // this entry's field changed, and no other
    for (std::size_t i = 0; i < va.size(); ++i) {
      INFO("field of " << settings_table()[i].name);
      CHECK((va[i] != base[i]) == (&settings_table()[i] == &e));
    }
    // get() writes what set() reads
    render_settings c = defaults;
    apply_setting(c, e.name + "=" + e.get(a));
    CHECK(snapshot(c) == va);
  }
  // the fields themselves, for a few entries
  render_settings s;
  apply_setting(s, "camera-split=3");
  apply_setting(s, "ray-cv-level=2");
  apply_setting(s, "cache-bounces=4");
  CHECK(*s.options.integrator.camera_split == 3.0f);
  CHECK(*s.options.integrator.ray_cv_level == 2);
  CHECK(*s.options.integrator.cache_bounces == 4);
  apply_setting(s, "camera-split=0");  // 0, -1: the autos' old encodings
  apply_setting(s, "ray-cv-level=-1");
  apply_setting(s, "cache-bounces=auto");
  CHECK_FALSE(s.options.integrator.camera_split);
  CHECK_FALSE(s.options.integrator.ray_cv_level);
  CHECK_FALSE(s.options.integrator.cache_bounces);
  apply_setting(s, "max-directional-depth=2");
  apply_setting(s, "budget-mb=64");
  apply_setting(s, "learning=immediate");
  apply_setting(s, "step=0.5");
  apply_setting(s, "strategy=mc");
  CHECK(s.options.cache.max_directional_depth == 2u);
  CHECK(s.options.cache.memory_budget == std::size_t(64) << 20);
  CHECK(s.options.learning == learning_mode::immediate);
  CHECK(s.options.integrator.optical_step == 0.5f);
  CHECK(*s.strategy == "mc");
  const render_settings f = from_cli({"--phase-aware", "--nee", "--max-depth", "6"});
  CHECK(*f.options.integrator.phase_aware);
  CHECK(f.options.integrator.nee);
  CHECK(f.options.cache.max_depth == 6u);
}

TEST_CASE("settings: out-of-range and unknown values are refused by both front ends",
          "[settings]") {
  const char* const bad[] = {"step=0",
                             "step=11",
                             "step=abc",
                             "step=",
                             "knots=9",
                             "knots=1.5",
                             "knots=-1",
                             "deep-knots=9",
                             "ray-cv-level=13",
                             "ray-cv-level=-2",
                             "camera-split=-1",
                             "camera-split=9",
                             "camera-split=nan",
                             "cache-bounces=-1",
                             "cache-bounces=2e6",
                             "max-bounces=-1",
                             "learning=fast",
                             "estimator=foo",
                             "deep-estimator=ray-march",
                             "splitting=both",
                             "strategy=is2_cv0",
                             "threshold=0.5",
                             "max-depth=13",
                             "max-depth=-1",
                             "max-directional-depth=13",
                             "budget-mb=0",
                             "stage-spp=0",
                             "window-high=0",
                             "window-low=-1",
                             "defensive=1.5",
                             "s-max=9",
                             "surface-defensive=-0.1",
                             "nee=2",
                             "phase-aware=yes"};
  for (const char* item : bad) {
    const std::string text = item, key = text.substr(0, text.find('=')),
                      value = text.substr(text.find('=') + 1);
    INFO(text);
    render_settings s;
    CHECK_THROWS_WITH(apply_setting(s, text), Catch::Contains(key + ": '" + value + "'"));
    const setting* e = find_setting(key);
    REQUIRE(e);
    CHECK_THROWS_WITH(apply_setting(s, text), Catch::Contains(e->values));  // the accepted values
    if (e->kind == setting::form::value)
      CHECK_THROWS_AS(from_cli({"--" + key, value}), CLI::ParseError);
  }
  render_settings s;
  CHECK_THROWS_WITH(apply_setting(s, "split=2"),
                    Catch::Contains("unknown setting 'split'") && Catch::Contains("camera-split"));
  CHECK_THROWS_WITH(apply_setting(s, "step"), Catch::Contains("key=value"));
  CHECK_THROWS_AS(from_cli({"--split", "2"}), CLI::ExtrasError);
  CHECK_THROWS_AS(from_cli({"--phase-aware", "--no-phase-aware"}), CLI::ExcludesError);
}

TEST_CASE("settings: smc-render's help lists every entry with its help", "[settings]") {
  render_settings s;
  CLI::App app;
  add_options(app, s);
  const std::string help = app.help();
  for (const setting& e : settings_table()) {
    INFO(e.name);
    CHECK(help.find("--" + e.name + " ") != std::string::npos);
    CHECK(help.find(e.help) != std::string::npos);
    if (e.kind == setting::form::flag_pair) CHECK(help.find(e.help_off) != std::string::npos);
  }
}

TEST_CASE("settings: resolve makes the automatic choices as before", "[settings]") {
  const world testbed, two_lights = load_scene("two-lights"), cloud = load_scene("cloud");
  const render_settings defaults;
  const render_options t = resolve(testbed, defaults);
  CHECK(*t.integrator.camera_split == 5.0f);
  CHECK(*resolve(two_lights, defaults).integrator.camera_split == 2.0f);
  CHECK(*resolve(cloud, defaults).integrator.camera_split == 5.0f);
  CHECK(*t.integrator.deep == estimator_kind::ray_cv);
  CHECK(*resolve(cloud, defaults).integrator.deep == estimator_kind::free_flight);
  CHECK(*t.integrator.cache_bounces == std::numeric_limits<int>::max());
  CHECK(*resolve(cloud, defaults).integrator.cache_bounces == 1);
  CHECK_FALSE(*t.integrator.phase_aware);
  CHECK(*resolve(cloud, defaults).integrator.phase_aware);
  CHECK_FALSE(t.integrator.ray_cv_level);  // the leaves
  CHECK(t.strategy == "is1_cv2");
  // explicit choices are kept
  render_settings s;
  apply_setting(s, "camera-split=3");
  apply_setting(s, "deep-estimator=ray-cv");
  apply_setting(s, "phase-aware=0");
  const render_options c = resolve(cloud, s);
  CHECK(*c.integrator.camera_split == 3.0f);
  CHECK(*c.integrator.deep == estimator_kind::ray_cv);
  CHECK(*c.integrator.cache_bounces == std::numeric_limits<int>::max());
  CHECK_FALSE(*c.integrator.phase_aware);

  // as the integrator resolves them, and resolving twice changes nothing
  for (const world* scene : {&testbed, &two_lights, &cloud})
    for (const char* kind : {"free-flight", "ray-march", "ray-cv"}) {
      INFO(scene->name << " " << kind);
      render_settings k;
      apply_setting(k, std::string("estimator=") + kind);
      const render_options o = resolve(*scene, k);
      smc::radiance_cache_config cfg;
      cfg.bounds = scene->box;
      const smc::radiance_cache<glm::vec3> cache(cfg);
      const integrator_settings used =
          integrator<smc::is1_cv2>(*scene, cache, k.options.integrator).settings();
      CHECK(*o.integrator.camera_split == *used.camera_split);
      CHECK(*o.integrator.deep == *used.deep);
      CHECK(*o.integrator.cache_bounces == *used.cache_bounces);
      CHECK(*o.integrator.phase_aware == *used.phase_aware);
      render_settings again;
      again.options = o;
      again.strategy = o.strategy;
      CHECK(snapshot(again) == snapshot(render_settings{resolve(*scene, again), o.strategy}));
    }

  // bdpt: strategy mc by default, from either front end; a cached strategy refused
  render_settings b;
  apply_setting(b, "estimator=bdpt");
  CHECK(resolve(two_lights, b).strategy == "mc");
  CHECK(resolve(two_lights, from_cli({"--estimator", "bdpt"})).strategy == "mc");
  apply_setting(b, "strategy=is1_cv2");
  CHECK_THROWS_AS(resolve(two_lights, b), std::invalid_argument);

  // combinations refused
  for (const std::vector<std::string>& items :
       std::vector<std::vector<std::string>>{{"estimator=ray-march", "cache-bounces=2"},
                                             {"estimator=ray-march", "nee=1"},
                                             {"deep-estimator=ray-cv", "cache-bounces=2"},
                                             {"deep-estimator=free-flight", "splitting=efficiency"},
                                             {"window-low=6"}}) {
    render_settings r;
    for (const auto& item : items) apply_setting(r, item);
    INFO(items.front());
    CHECK_THROWS_AS(resolve(testbed, r), std::invalid_argument);
  }
}
