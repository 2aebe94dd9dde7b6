// The equal-time study: each configuration renders a scene (the testbed by default, or any
// scene smc-render takes) for the same wall time on the
// same threads, and its error against a long reference (its own noise removed, scenes.md) is
// compared with the first configuration's (plain free-flight MC by default). Repetitions are
// interleaved across configurations (A B C A B C ...) so that a shared, noisy machine slows
// every configuration alike.
//
//   smc-equal-time --reference REF.pfm --seconds 45 --threads 2 --repeat 3
//       --config "mc: strategy=mc estimator=free-flight" --config "smc: strategy=is1_cv2"
//       --csv out.csv --png out.png
//   smc-equal-time --scene two-lights --width 128 --reference REF.pfm --seconds 120
//       --config "mc: strategy=mc estimator=free-flight" --config "is1_cv2: strategy=is1_cv2"
//       --inset 40,60,24 --png figure4.png     (insets: x,y,size crops, magnified below)
//
// A configuration is "name: key=value ...", the keys smc-render's options without the dashes
// (settings.hpp; smc-equal-time --help lists them): strategy, estimator, deep-estimator, step,
// knots, deep-knots, ray-cv-level, splitting, camera-split, window-low, window-high,
// cache-bounces, max-bounces, s-max, defensive, surface-defensive, phase-aware (auto|0|1),
// nee (0|1), threshold, max-depth, max-directional-depth, budget-mb, learning, stage-spp.
// Unset keys keep smc-render's defaults.
#include "image.hpp"
#include "progress.hpp"
#include "renderer.hpp"
#include "scene_file.hpp"
#include "settings.hpp"

#include <CLI/CLI.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <optional>
#include <sstream>
#include <stdexcept>

namespace {

struct configuration {
  std::string name;
  render::render_options options;
};

// "name: key=value ..." over base, resolved for the scene.
configuration parse(const std::string& text, const render::world& scene,
                    const render::render_settings& base) {
  configuration c{text, {}};
  std::string body = text;
  const auto colon = text.find(':');
  if (colon != std::string::npos) {
    c.name = text.substr(0, colon);
    body = text.substr(colon + 1);
  }
  render::render_settings s = base;
  std::istringstream in(body);
  for (std::string item; in >> item;) render::apply_setting(s, item);
  c.options = render::resolve(scene, s);
  return c;
}

struct tally {
  double mse = 0.0, spp = 0.0, paths_per_s = 0.0, vertices_per_path = 0.0;
  int runs = 0;
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"smc-equal-time: configurations of a scene at equal wall time"};
  std::vector<std::string> configs, insets;
  std::string scene_name = "testbed";
  float exposure = 1.0f;
  std::string reference, csv_path, png;
  double seconds = 20.0;
  float albedo = 0.8f, anisotropy = 0.0f;
  int threads = 2, repeat = 1, width = 64;
  std::uint64_t seed = 1;
  app.add_option("--config", configs, "name: key=value ... (the first is the baseline)")
      ->required();
  app.add_option("--reference", reference, "reference PFM (REF_stderr.pfm beside it)")
      ->required()
      ->check(CLI::ExistingFile);
  app.add_option("--seconds", seconds, "wall time per run")->check(CLI::PositiveNumber);
  app.add_option("--scene", scene_name,
                 "testbed | two-lights | cloud | window | a scene file (.json)");
  auto* albedo_opt =
      app.add_option("--albedo", albedo, "(default: the scene's)")->check(CLI::Range(0.0f, 1.0f));
  auto* anisotropy_opt = app.add_option("--anisotropy", anisotropy, "HG g (default: the scene's)")
                             ->check(CLI::Range(-0.99f, 0.99f));
  app.add_option("--inset", insets, "x,y,size: a square crop shown magnified below the renders");
  app.add_option("--exposure", exposure, "PNG exposure")->check(CLI::PositiveNumber);
  app.add_option("--threads", threads)->check(CLI::Range(1, 256));
  app.add_option("--repeat", repeat, "runs per configuration (seeds seed, seed + 1, ...)")
      ->check(CLI::Range(1, 1000));
  app.add_option("--width", width, "image width and height")->check(CLI::Range(4, 4096));
  app.add_option("--seed", seed);
  app.add_option("--csv", csv_path, "one row per run");
  app.add_option("--png", png,
                 "the last run of each configuration side by side, its error x 25 below, 4x");
  app.footer("configuration keys (smc-render's options, settings.hpp):\n" +
             render::settings_summary());
  CLI11_PARSE(app, argc, argv);

  try {
    render::world scene = render::load_scene(scene_name);
    render::override_medium(
        scene,
        scene_name == "testbed" || albedo_opt->count() > 0 ? std::optional<float>(albedo)
                                                           : std::nullopt,
        anisotropy_opt->count() > 0 ? std::optional<float>(anisotropy) : std::nullopt);
    const render::reference ref = render::load_reference(reference);
    render::render_settings base;
    base.options.width = base.options.height = width;
    base.options.threads = threads;
    std::vector<configuration> list;
    for (const auto& c : configs) list.push_back(parse(c, scene, base));
    std::vector<tally> t(list.size());
    std::vector<render::image> last(list.size());
    std::ofstream csv;
    if (!csv_path.empty()) {
      csv.open(csv_path);
      csv << "name,config,run,seed,seconds,spp,rmse,mse,paths_per_s,vertices_per_path\n";
    }
    for (int r = 0; r < repeat; ++r)
      for (std::size_t i = 0; i < list.size(); ++i) {
        render::render_options o = list[i].options;
        o.seed = seed + std::uint64_t(r);
        render::render_session s(scene, o);
        s.set_time_budget(seconds);
        render::progress_bar bar(list[i].name + " run " + std::to_string(r + 1));
        while (s.seconds() < seconds || s.spp() == 0) {
          s.run_pass();
          bar.update(std::min(1.0, s.seconds() / seconds), "spp " + std::to_string(s.spp()));
        }
        bar.finish();
        last[i] = s.mean();
        const double rmse = ref.rmse(last[i]);
        const auto& st = s.stats();
        const double pps = double(st.paths) / s.seconds();
        const double vpp = double(st.vertices) / double(st.paths);
        t[i].mse += rmse * rmse;
        t[i].spp += s.spp();
        t[i].paths_per_s += pps;
        t[i].vertices_per_path += vpp;
        ++t[i].runs;
        if (csv)
          csv << list[i].name << ",\"" << configs[i] << "\"," << r << "," << o.seed << ","
              << s.seconds() << "," << s.spp() << "," << rmse << "," << rmse * rmse << "," << pps
              << "," << vpp << "\n";
      }
    std::printf("\n%s albedo %.2f, %dx%d, %.0f s per run, %d threads, %d run(s) each\n",
                scene.name.c_str(), double(scene.albedo), width, width, seconds, threads, repeat);
    std::printf("%-22s %10s %9s %11s %12s %12s %10s %10s\n", "configuration", "RMSE", "spp",
                "paths/s", "vert/path", "MSE ratio", "cost", "fewer spp");
    const double mse0 = t[0].mse / t[0].runs, pps0 = t[0].paths_per_s / t[0].runs;
    const double spp0 = t[0].spp / t[0].runs;
    for (std::size_t i = 0; i < list.size(); ++i) {
      const double n = t[i].runs, mse = t[i].mse / n;
      std::printf("%-22s %10.3e %9.0f %11.3g %12.2f %11.2fx %9.2fx %9.2fx\n", list[i].name.c_str(),
                  std::sqrt(mse), t[i].spp / n, t[i].paths_per_s / n, t[i].vertices_per_path / n,
                  mse0 / mse, pps0 / (t[i].paths_per_s / n), (mse0 * spp0) / (mse * t[i].spp / n));
    }
    std::printf(
        "(MSE ratio: the baseline's MSE over this one's at equal time; cost: time per "
        "camera path relative to the baseline; fewer spp: the baseline's variance per "
        "sample over this one's, i.e. how many fewer samples reach equal error)\n");
    if (!png.empty()) {  // the renders; |render - reference| x 25; each inset magnified
      std::vector<render::image> errors;
      for (const auto& img : last) errors.push_back(render::error_image(img, ref.mean, 25.0f));
      const int k = width >= 256 ? 1 : (width >= 128 ? 2 : 4);
      std::vector<render::image> rows{render::enlarge(render::side_by_side(last, 2), k),
                                      render::enlarge(render::side_by_side(errors, 2), k)};
      for (const auto& spec : insets) {
        int x0 = 0, y0 = 0, size = 0;
        char c1 = 0, c2 = 0;
        std::istringstream in(spec);
        if (!(in >> x0 >> c1 >> y0 >> c2 >> size) || c1 != ',' || c2 != ',' || size <= 0 ||
            x0 < 0 || y0 < 0 || x0 + size > width || y0 + size > width)
          throw std::invalid_argument("--inset wants x,y,size inside the image: " + spec);
        std::vector<render::image> crops;
        for (const auto& img : last) {
          render::image crop(size, size);
          for (int y = 0; y < size; ++y)
            for (int x = 0; x < size; ++x) crop.at(x, y) = img.at(x0 + x, y0 + y);
          // as wide as one render at its scale
          crops.push_back(render::enlarge(crop, std::max(1, width * k / size)));
        }
        rows.push_back(render::side_by_side(crops, 2 * k));
      }
      render::write_png(render::stacked(rows, 2 * k), png, exposure);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "smc-equal-time: %s\n", e.what());
    return 1;
  }
  return 0;
}
