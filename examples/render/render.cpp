// smc-render: the reference volumetric path tracer (docs/scenes.md: the built-in testbed and
// two-lights scenes, or a JSON scene file), with the SMC radiance cache in any of the paper's
// strategies and three estimators.
//
//   smc-render --scene testbed --albedo 0.8 --width 64 --height 64 --spp 256
//              --strategy is1_cv2 --threshold 256 --seed 1 --threads 2 --output out.pfm
//   smc-render --scene two-lights --time 30 --threads 2 --png two-lights.png
#include "image.hpp"
#include "progress.hpp"
#include "renderer.hpp"
#include "scene_file.hpp"

#include <CLI/CLI.hpp>

#include <cmath>
#include <cstdio>
#include <exception>
#include <limits>
#include <optional>
#include <string>

int main(int argc, char** argv) {
  CLI::App app{"smc-render: a volumetric path tracer with a sequential Monte Carlo radiance cache"};
  std::string scene_name = "testbed", strategy = "is1_cv2", estimator = "ray-cv", output, png;
  std::string deep = "auto";
  float albedo = 0.8f, anisotropy = 0.0f;
  int width = 64, height = 64, spp = 0, threads = 1;
  const render::render_options defaults;
  double time_budget = 0.0, threshold = defaults.cache.threshold, budget_mb = 1024.0;
  std::uint64_t seed = 1;
  std::uint32_t max_depth = defaults.cache.max_depth;
  render::integrator_settings settings;
  bool quiet = false;
  std::string learning = "staged", save_cache, load_cache;
  int stage_spp = 1;
  app.add_option("--scene", scene_name,
                 "testbed | two-lights | cloud | window | a scene file (.json, docs/scenes.md)");
  auto* albedo_opt = app.add_option("--albedo", albedo,
                                    "single-scattering albedo (default: the scene's; testbed 0.8)")
                         ->check(CLI::Range(0.0f, 1.0f));
  auto* anisotropy_opt =
      app.add_option("--anisotropy", anisotropy,
                     "Henyey-Greenstein g of the medium (default: the scene's; 0 isotropic)")
          ->check(CLI::Range(-0.99f, 0.99f));
  app.add_option("--width", width, "image width")->check(CLI::Range(1, 16384));
  app.add_option("--height", height, "image height")->check(CLI::Range(1, 16384));
  auto* spp_opt = app.add_option("--spp", spp, "samples per pixel")->check(CLI::Range(1, 1 << 24));
  auto* time_opt =
      app.add_option("--time", time_budget, "render for this many seconds instead of --spp")
          ->check(CLI::PositiveNumber);
  spp_opt->excludes(time_opt);
  auto* strategy_opt = app.add_option("--strategy", strategy,
                                      "mc (= is0_cv0) or is{0,1}_cv{0,1,2} (bdpt: mc, the default)")
                           ->check(CLI::IsMember({"mc", "is0_cv0", "is0_cv1", "is0_cv2", "is1_cv0",
                                                  "is1_cv1", "is1_cv2"}));
  auto* estimator_opt =
      app.add_option("--estimator", estimator,
                     "free-flight | ray-march | ray-cv | bdpt (bidirectional, no cache)")
          ->check(CLI::IsMember({"free-flight", "ray-march", "ray-cv", "bdpt"}));
  app.add_option("--deep-estimator", deep,
                 "ray-cv: the estimator below the camera segment, ray-cv | free-flight (default "
                 "auto: free-flight in a voxel medium, ray-cv otherwise)")
      ->check(CLI::IsMember({"auto", "ray-cv", "free-flight"}));
  app.add_option("--step", settings.optical_step, "ray-march optical step")
      ->check(CLI::Range(1e-3f, 10.0f));
  app.add_option("--knots", settings.knots,
                 "ray-cv: G' through this many knots along the ray (0: piecewise constant on the "
                 "octree nodes of --ray-cv-level)")
      ->check(CLI::Range(0, 8));
  app.add_option("--deep-knots", settings.deep_knots,
                 "ray-cv: knots of the segments below the camera's (0: as --knots)")
      ->check(CLI::Range(0, 8));
  app.add_option("--ray-cv-level", settings.ray_cv_level,
                 "ray-cv: the octree level G' reads (-1: the leaves)")
      ->check(CLI::Range(-1, 12));
  std::string splitting = "roulette";
  app.add_option("--splitting", splitting,
                 "ray-cv continuations: roulette (s = W) | efficiency (EARS-style, from the "
                 "leaves' residual moments and each pixel's variance and cost)")
      ->check(CLI::IsMember({"roulette", "efficiency"}));
  app.add_option("--camera-split", settings.camera_split,
                 "roulette: s = this x W on the camera segment (splitting above 1/W; default "
                 "0: 5 in a medium alone, 2 with surfaces)")
      ->check(CLI::Range(0.0f, 8.0f));
  app.add_option("--window-low", settings.window_low,
                 "roulette: below this throughput (x 1/camera split) a segment's continuations "
                 "are rouletted up to it (0: never)")
      ->check(CLI::Range(0.0f, 1e30f));
  app.add_option("--window-high", settings.window_high,
                 "roulette: above this throughput (x 1/camera split) a segment's continuations "
                 "are split down to it (inf: never)")
      ->check(CLI::Range(1e-6f, std::numeric_limits<float>::infinity()));
  app.add_option("--cache-bounces", settings.cache_bounces,
                 "free flight: read and record the cache at vertices of fewer scattering events "
                 "before them, plain MC deeper (default 0, auto: 1 under a ray-cv camera segment "
                 "with free flight below, else no limit)")
      ->check(CLI::Range(0, 1000000));
  app.add_option("--max-bounces", settings.max_bounces,
                 "cut paths after this many scattering events (1: single scattering; default: "
                 "no cut)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--s-max", settings.s_max, "efficiency: the largest s")
      ->check(CLI::Range(1e-3f, 8.0f));
  app.add_option("--defensive", settings.defensive, "is1 mixture weight of phase sampling")
      ->check(CLI::Range(0.0f, 1.0f));
  app.add_option("--surface-defensive", settings.surface_defensive,
                 "is1 mixture weight of cosine sampling at surface vertices")
      ->check(CLI::Range(0.0f, 1.0f));
  bool phase_aware_on = false, phase_aware_off = false;
  auto* aware = app.add_flag("--phase-aware", phase_aware_on,
                             "control variates c_k x phase(w_k) and is1 sampling of q_k x "
                             "phase(w_k) (default: on iff the medium is anisotropic)");
  app.add_flag("--no-phase-aware", phase_aware_off, "the paper's control variate and sampling")
      ->excludes(aware);
  app.add_flag("--nee", settings.nee,
               "next-event estimation of the emitters (MIS, balance heuristic); free-flight and "
               "ray-cv");
  app.add_option("--threshold", threshold, "refinement criterion T (mean record counter)")
      ->check(CLI::Range(1.0, 1e12));
  app.add_option("--max-depth", max_depth, "octree depth bound")->check(CLI::Range(0u, 12u));
  std::uint32_t max_dir_depth = defaults.cache.max_directional_depth;
  app.add_option("--max-directional-depth", max_dir_depth,
                 "depth after which splits are spatial only (directional resolution capped at "
                 "2^(d+1) x 2^d)")
      ->check(CLI::Range(0u, 12u));
  app.add_option("--budget-mb", budget_mb, "cache memory budget in MiB")
      ->check(CLI::PositiveNumber);
  app.add_option("--seed", seed, "random seed");
  app.add_option("--threads", threads, "render threads")->check(CLI::Range(1, 256));
  app.add_option("--output", output, "PFM output");
  app.add_option("--png", png, "tone-mapped sRGB PNG output");
  std::string output_stderr;
  app.add_option("--output-stderr", output_stderr,
                 "PFM of each pixel's standard error (plain MC: a reference's noise, for "
                 "--reference)");
  app.add_option("--learning", learning,
                 "staged (any thread count, reproducible) | immediate (paper-exact, 1 thread)")
      ->check(CLI::IsMember({"staged", "immediate"}));
  app.add_option("--stage-spp", stage_spp, "passes per learning stage")
      ->check(CLI::Range(1, 1 << 20));
  app.add_option("--save-cache", save_cache, "save the learned cache at the end");
  app.add_option("--load-cache", load_cache, "warm-start from a saved cache")
      ->check(CLI::ExistingFile);
  app.add_flag("--quiet", quiet, "no progress bar");
  std::string reference;
  app.add_option("--reference", reference,
                 "print the RMSE against this PFM (its standard error REF_stderr.pfm beside it is "
                 "subtracted when present)");
  CLI11_PARSE(app, argc, argv);
  if (spp == 0 && time_budget == 0.0) spp = 16;
  if (estimator_opt->count() > 0 && estimator == "bdpt" && strategy_opt->count() == 0)
    strategy = "mc";

  try {
    render::world scene = render::load_scene(scene_name);
    render::override_medium(
        scene, albedo_opt->count() > 0 ? std::optional<float>(albedo) : std::nullopt,
        anisotropy_opt->count() > 0 ? std::optional<float>(anisotropy) : std::nullopt);
    render::render_options opt;
    opt.width = width;
    opt.height = height;
    opt.strategy = strategy;
    opt.seed = seed;
    opt.threads = threads;
    opt.learning =
        learning == "immediate" ? render::learning_mode::immediate : render::learning_mode::staged;
    opt.stage_spp = stage_spp;
    if (!render::parse_estimator(estimator, settings.kind))
      throw std::invalid_argument("bad --estimator");
    if (!render::parse_deep(deep, settings.deep))
      throw std::invalid_argument("bad --deep-estimator");
    settings.splitting = splitting == "efficiency" ? render::splitting_kind::efficiency
                                                   : render::splitting_kind::roulette;
    if (phase_aware_on || phase_aware_off) settings.phase_aware = phase_aware_on;
    opt.integrator = settings;
    opt.cache.threshold = threshold;
    opt.cache.max_depth = max_depth;
    opt.cache.max_directional_depth = max_dir_depth;
    opt.cache.memory_budget = std::size_t(budget_mb * 1024.0 * 1024.0);
    if (!output_stderr.empty() && strategy != "mc" && strategy != "is0_cv0")
      throw std::invalid_argument(
          "--output-stderr: per-pixel errors need independent samples (strategy mc)");
    render::render_session session(scene, opt);
    if (!load_cache.empty()) session.load_cache(load_cache);
    render::progress_bar bar(std::string(estimator) + " " + strategy, !quiet);
    while (time_budget > 0.0 ? session.seconds() < time_budget : session.spp() < spp) {
      session.run_pass();
      const double f =
          time_budget > 0.0 ? session.seconds() / time_budget : double(session.spp()) / spp;
      bar.update(f > 1.0 ? 1.0 : f, "spp " + std::to_string(session.spp()));
    }
    bar.finish();
    const render::image img = session.mean();
    if (!output.empty()) render::write_pfm(img, output);
    if (!output_stderr.empty()) render::write_pfm(session.standard_error(), output_stderr);
    if (!save_cache.empty()) session.save_cache(save_cache);
    if (!png.empty()) render::write_png(img, png);

    {
      // the image mean and its standard error from the passes' means (martingale differences
      // around the true mean, also while the cache learns: render_session::pass_means)
      const render::mean_estimate m = render::mean_of_passes(session.pass_means());
      std::printf("image mean %.6f +- %.2e (standard error over %zu passes)\n", m.mean, m.se,
                  session.pass_means().size());
    }
    if (!reference.empty()) {
      const render::reference ref = render::load_reference(reference);
      double ref_mean = 0.0;
      for (const auto& p : ref.mean.pixels)
        ref_mean += double(p.x + p.y + p.z) / (3.0 * double(ref.mean.pixels.size()));
      std::printf("RMSE %.4e against %s (reference noise %.2e removed); its mean %.6f\n",
                  ref.rmse(img), reference.c_str(), std::sqrt(ref.noise_mse), ref_mean);
    }
    const auto& st = session.stats();
    const double secs = session.seconds();
    session.end_stage();  // the records of a last, partial stage
    // the estimator as the integrator resolved its automatic choices
    const render::integrator_settings& used = session.integrator_used();
    std::string how = estimator;
    if (used.kind == render::estimator_kind::ray_cv) {
      char split[32];
      std::snprintf(split, sizeof split, "%g", double(used.camera_split));
      how += std::string(" (camera split ") + split + ", " + render::estimator_name(*used.deep) +
             " below)";
    }
    if (session.uses_cache() && used.cache_bounces < std::numeric_limits<int>::max() &&
        used.kind != render::estimator_kind::ray_march)
      how += ", plain MC after " + std::to_string(used.cache_bounces) + " scattering(s)";
    if (session.uses_cache() && used.phase_aware.value_or(false)) how += ", phase-aware";
    std::printf(
        "scene %s, albedo %.2f, %dx%d, estimator %s, strategy %s%s, %s learning, threads %d\n",
        scene.name.c_str(), double(scene.albedo), width, height, how.c_str(), strategy.c_str(),
        settings.nee ? " + NEE" : "", learning.c_str(), threads);
    std::printf(
        "time %.3f s, %d spp, %.3g paths/s, %.3g vertices/s, %.2f vertices/path, max weight %.1f\n",
        secs, session.spp(), double(st.paths) / secs, double(st.vertices) / secs,
        double(st.vertices) / double(st.paths), double(st.max_weight));
    if (session.uses_cache() && learning == "staged")
      std::printf(
          "staged records: peak %zu per stage of %d spp, %zu B each (%.2f MB)\n",
          session.peak_stage_records(), stage_spp, render::render_session::bytes_per_record(),
          double(session.peak_stage_records() * render::render_session::bytes_per_record()) / 1e6);
    if (session.uses_cache()) {
      const auto cs = session.cache().stats();
      std::printf(
          "cache: depth %u, nodes %zu, leaves %zu, cells %llu, %.2f MB (%.1f B/cell), records "
          "%llu, "
          "splits %llu, refused depth/budget %llu/%llu, rejected %llu\n",
          cs.depth, cs.nodes, cs.leaves, static_cast<unsigned long long>(cs.cells),
          double(cs.bytes) / 1e6, double(cs.bytes) / double(cs.cells),
          static_cast<unsigned long long>(cs.records), static_cast<unsigned long long>(cs.splits),
          static_cast<unsigned long long>(cs.refused_depth),
          static_cast<unsigned long long>(cs.refused_budget),
          static_cast<unsigned long long>(cs.rejected_records));
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "smc-render: %s\n", e.what());
    return 1;
  }
  return 0;
}
