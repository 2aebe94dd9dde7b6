// The reproduction of the paper's Figure 3 on the testbed (docs/results.md): for each albedo,
// a plain-MC reference (cached on disk with its spp and per-pixel standard error), then for
// each estimator and strategy a progressive render to spp = 1, 4, …, max, recording RMSE
// (the reference's own noise subtracted, scenes.md), seconds and efficiency 1/(MSE·s).
//
//   smc-figure3 [--albedo 1 0.8 0.5] [--estimator free-flight ray-march ray-cv]
//               [--strategy mc is0_cv1 …] [--max-spp 4096] [--max-seconds 120]
//               [--ref-spp 1048576] [--ref-dir docs/data/ref] [--threshold 128]
//               [--defensive 0.1]
//               [--csv figure3.csv] [--threads 2 (references, staged renders)]
//               [--learning immediate|staged]
#include "image.hpp"
#include "progress.hpp"
#include "renderer.hpp"

#include <CLI/CLI.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

namespace {

struct reference {
  render::image mean, stderr_img;
  int spp = 0;
  double noise_mse = 0.0;  // mean of stderr² over pixels and channels
};

reference load_or_render_reference(const render::world& scene, int width, int spp, int threads,
                                   const std::string& dir) {
  std::ostringstream stem;
  stem << dir << "/ref_albedo" << scene.albedo << "_" << width << "_spp" << spp;
  reference ref;
  std::ifstream probe(stem.str() + ".pfm");
  if (probe) {
    ref.mean = render::read_pfm(stem.str() + ".pfm");
    ref.stderr_img = render::read_pfm(stem.str() + "_stderr.pfm");
    ref.spp = spp;
    std::fprintf(stderr, "reference: loaded %s.pfm\n", stem.str().c_str());
  } else {
    render::render_options opt;
    opt.width = opt.height = width;
    opt.strategy = "mc";
    opt.integrator.kind = render::estimator_kind::free_flight;
    opt.threads = threads;
    opt.seed = 987654321;
    render::render_session s(scene, opt);
    render::progress_bar bar("reference albedo " + std::to_string(scene.albedo));
    while (s.spp() < spp) {
      s.run_pass();
      bar.update(double(s.spp()) / spp, "spp " + std::to_string(s.spp()));
    }
    bar.finish();
    ref.mean = s.mean();
    ref.stderr_img = s.standard_error();
    ref.spp = spp;
    render::write_pfm(ref.mean, stem.str() + ".pfm");
    render::write_pfm(ref.stderr_img, stem.str() + "_stderr.pfm");
    render::write_png(ref.mean, stem.str() + ".png");
  }
  for (const auto& p : ref.stderr_img.pixels) ref.noise_mse += double(glm::dot(p, p)) / 3.0;
  ref.noise_mse /= double(ref.stderr_img.pixels.size());
  return ref;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "smc-figure3: RMSE and efficiency against spp on the testbed (the paper's Figure 3)"};
  std::vector<float> albedos{1.0f, 0.8f, 0.5f};
  std::vector<std::string> estimators{"free-flight", "ray-march", "ray-cv"};
  std::vector<std::string> strategies{"mc", "is0_cv1", "is0_cv2", "is1_cv0", "is1_cv1", "is1_cv2"};
  std::vector<float> defensives{0.1f};
  std::vector<double> thresholds{render::render_options().cache.threshold};
  std::vector<int> levels{-1};
  int max_spp = 4096, ref_spp = 1 << 20, width = 64, threads = 2;
  double max_seconds = 120.0;
  std::string ref_dir = SMC_REFERENCE_DIR, csv_path = "figure3.csv";
  app.add_option("--albedo", albedos)->check(CLI::Range(0.0f, 1.0f));
  app.add_option("--estimator", estimators)
      ->check(CLI::IsMember({"free-flight", "ray-march", "ray-cv"}));
  app.add_option("--strategy", strategies)
      ->check(
          CLI::IsMember({"mc", "is0_cv0", "is0_cv1", "is0_cv2", "is1_cv0", "is1_cv1", "is1_cv2"}));
  app.add_option("--defensive", defensives, "one run per value (is1 strategies)")
      ->check(CLI::Range(0.0f, 1.0f));
  app.add_option("--threshold", thresholds, "one run per value (cache strategies)")
      ->check(CLI::Range(1.0, 1e9));
  app.add_option("--ray-cv-level", levels, "ray-cv: one run per octree level of G' (-1: leaves)")
      ->check(CLI::Range(-1, 12));
  app.add_option("--max-spp", max_spp)->check(CLI::Range(1, 1 << 20));
  app.add_option("--max-seconds", max_seconds,
                 "stop a configuration at the first checkpoint past this");
  app.add_option("--ref-spp", ref_spp)->check(CLI::Range(1, 1 << 24));
  app.add_option("--ref-dir", ref_dir);
  app.add_option("--width", width)->check(CLI::Range(4, 1024));
  app.add_option("--threads", threads, "threads for the reference and staged renders")
      ->check(CLI::Range(1, 64));
  app.add_option("--csv", csv_path);
  std::string learning = "immediate";
  int stage_spp = 1;
  app.add_option("--learning", learning, "immediate (paper-exact) | staged")
      ->check(CLI::IsMember({"immediate", "staged"}));
  app.add_option("--stage-spp", stage_spp, "passes per stage (staged)")
      ->check(CLI::Range(1, 1 << 20));
  CLI11_PARSE(app, argc, argv);

  std::ofstream csv(csv_path);
  if (!csv) {
    std::fprintf(stderr, "cannot write %s\n", csv_path.c_str());
    return 1;
  }
  csv << "albedo,estimator,strategy,threshold,defensive,level,learning,spp,seconds,rmse,mse,"
         "efficiency,"
         "max_weight,vertices_per_path,cells\n";
  for (float albedo : albedos) {
    render::world scene;
    scene.albedo = albedo;
    const reference ref = load_or_render_reference(scene, width, ref_spp, threads, ref_dir);
    for (const auto& est : estimators)
      for (const auto& strategy : strategies)
        for (double threshold : thresholds)
          for (float defensive : defensives)
            for (int level : levels) {
              const bool cache = strategy != "mc" && strategy != "is0_cv0";
              const bool is1 = strategy.rfind("is1", 0) == 0;
              if (!cache && threshold != thresholds.front()) continue;
              if (!is1 && defensive != defensives.front()) continue;
              if ((est != "ray-cv" || !cache) && level != levels.front()) continue;
              render::render_options opt;
              opt.width = opt.height = width;
              opt.strategy = strategy;
              render::parse_estimator(est, opt.integrator.kind);
              opt.integrator.defensive = defensive;
              if (level >= 0) opt.integrator.ray_cv_level = level;  // -1: the leaves
              opt.learning = learning == "staged" ? render::learning_mode::staged
                                                  : render::learning_mode::immediate;
              opt.stage_spp = stage_spp;
              if (opt.learning == render::learning_mode::staged) opt.threads = threads;
              opt.cache.threshold = threshold;
              opt.seed = 7;
              render::render_session s(scene, opt);
              render::progress_bar bar("a=" + std::to_string(albedo).substr(0, 3) + " " + est +
                                       " " + strategy);
              for (int checkpoint = 1; checkpoint <= max_spp; checkpoint *= 4) {
                while (s.spp() < checkpoint) {
                  s.run_pass();
                  bar.update(double(s.spp()) / max_spp, "spp " + std::to_string(s.spp()));
                }
                const double mse_raw = render::mean_squared_difference(s.mean(), ref.mean);
                const double mse = std::max(0.0, mse_raw - ref.noise_mse);
                const auto& st = s.stats();
                csv << albedo << "," << est << "," << strategy << "," << threshold << ","
                    << defensive << "," << level << "," << learning << "," << s.spp() << ","
                    << s.seconds() << "," << std::sqrt(mse) << "," << mse << ","
                    << (mse > 0.0 ? 1.0 / (mse * s.seconds()) : 0.0) << "," << st.max_weight << ","
                    << double(st.vertices) / double(st.paths) << ","
                    << (s.uses_cache() ? s.cache().stats().cells : 0) << "\n";
                csv.flush();
                if (s.seconds() > max_seconds) break;
              }
              bar.finish();
            }
  }
  return 0;
}
