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
#include "settings.hpp"

#include <CLI/CLI.hpp>

#include <cmath>
#include <cstdio>
#include <exception>
#include <limits>
#include <optional>
#include <string>

int main(int argc, char** argv) {
  CLI::App app{"smc-render: a volumetric path tracer with a sequential Monte Carlo radiance cache"};
  std::string scene_name = "testbed", output, png;
  float albedo = 0.8f, anisotropy = 0.0f;
  int width = 64, height = 64, spp = 0, threads = 1;
  double time_budget = 0.0;
  std::uint64_t seed = 1;
  render::render_settings settings;  // the renderer's settings (settings.hpp)
  bool quiet = false;
  std::string save_cache, load_cache;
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
  render::add_options(app, settings);
  app.add_option("--seed", seed, "random seed");
  app.add_option("--threads", threads, "render threads")->check(CLI::Range(1, 256));
  app.add_option("--output", output, "PFM output");
  app.add_option("--png", png, "tone-mapped sRGB PNG output");
  std::string output_stderr;
  app.add_option("--output-stderr", output_stderr,
                 "PFM of each pixel's standard error (plain MC: a reference's noise, for "
                 "--reference)");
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

  try {
    render::world scene = render::load_scene(scene_name);
    render::override_medium(
        scene, albedo_opt->count() > 0 ? std::optional<float>(albedo) : std::nullopt,
        anisotropy_opt->count() > 0 ? std::optional<float>(anisotropy) : std::nullopt);
    render::render_options opt = render::resolve(scene, settings);
    opt.width = width;
    opt.height = height;
    opt.seed = seed;
    opt.threads = threads;
    const std::string& strategy = opt.strategy;
    const std::string estimator = render::estimator_name(opt.integrator.kind);
    const bool immediate = opt.learning == render::learning_mode::immediate;
    if (!output_stderr.empty() && strategy != "mc" && strategy != "is0_cv0")
      throw std::invalid_argument(
          "--output-stderr: per-pixel errors need independent samples (strategy mc)");
    render::render_session session(scene, opt);
    if (!load_cache.empty()) session.load_cache(load_cache);
    if (time_budget > 0.0) session.set_time_budget(time_budget);
    render::progress_bar bar(std::string(estimator) + " " + strategy, !quiet);
    // (a timed render ends with at least one pass in the image, the pilot's not counted)
    while (time_budget > 0.0 ? session.seconds() < time_budget || session.spp() == 0
                             : session.spp() < spp) {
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
      std::snprintf(split, sizeof split, "%g", double(*used.camera_split));
      how += std::string(" (camera split ") + split + ", " + render::estimator_name(*used.deep) +
             " below)";
    }
    if (session.uses_cache() && *used.cache_bounces < std::numeric_limits<int>::max() &&
        used.kind != render::estimator_kind::ray_march)
      how += ", plain MC after " + std::to_string(*used.cache_bounces) + " scattering(s)";
    if (session.uses_cache() && used.phase_aware.value_or(false)) how += ", phase-aware";
    std::printf(
        "scene %s, albedo %.2f, %dx%d, estimator %s, strategy %s%s, %s learning, threads %d\n",
        scene.name.c_str(), double(scene.albedo), width, height, how.c_str(), strategy.c_str(),
        opt.integrator.nee ? " + NEE" : "", immediate ? "immediate" : "staged", threads);
    std::printf(
        "time %.3f s, %d spp, %.3g paths/s, %.3g vertices/s, %.2f vertices/path, max weight %.1f\n",
        secs, session.spp(), double(st.paths) / secs, double(st.vertices) / secs,
        double(st.vertices) / double(st.paths), double(st.max_weight));
    {
      using pr = render::render_session::pilot_result;
      const pr p = session.pilot();
      if (p != pr::none)
        std::printf(
            "pilot: %.2f s against plain MC and the estimator without the cache, the cache %.3gx "
            "as efficient as the better: %s\n",
            session.pilot_seconds(), session.pilot_ratio(),
            p == pr::cache   ? "kept the cache"
            : p == pr::plain ? "plain MC (free flight) from then on"
                             : "the estimator without the cache from then on");
      // efficiency: 1 / (variance x seconds) per pass, over the judged passes
      auto report = [](const char* what, const auto& entries) {
        if (entries.empty()) return;
        std::printf("%s efficiency (judged passes):", what);
        for (const auto& e : entries)
          std::printf(" %s %.3g (%d)%s", e.label.c_str(), e.efficiency, e.passes,
                      &e == &entries.back() ? "\n" : ";");
      };
      report("pilot", session.pilot_report());
      report("tuning window", session.tuning_report());
      if (!session.tuning_report().empty())
        std::printf("tuning window: %s\n", session.retuned() ? "retuned (the estimator line above)"
                                                             : "kept the settings as configured");
    }
    if (session.uses_cache()) {  // the vertex policy's choices, per bounce
      std::printf("in-scatter vertices (cache / blend / lobe sampling / plain / no cache read):");
      for (int b = 0; b < render::path_stats::bounce_rows; ++b) {
        const auto& u = st.uses[b];
        double n = 0.0;
        for (auto c : u) n += double(c);
        if (!(n > 0.0)) continue;
        using ps = render::path_stats;
        std::printf("%s bounce %d%s %.0f%%/%.0f%%/%.0f%%/%.0f%%/%.0f%%", b ? ";" : "", b,
                    b == ps::bounce_rows - 1 ? "+" : "", 100.0 * double(u[ps::use_cache]) / n,
                    100.0 * double(u[ps::use_blend]) / n, 100.0 * double(u[ps::use_lobe]) / n,
                    100.0 * double(u[ps::use_plain]) / n, 100.0 * double(u[ps::use_none]) / n);
      }
      std::printf("\n");
    }
    if (session.uses_cache() && !immediate)
      std::printf(
          "staged records: peak %zu per stage of %d spp, %zu B each (%.2f MB)\n",
          session.peak_stage_records(), opt.stage_spp, render::render_session::bytes_per_record(),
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
