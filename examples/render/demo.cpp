// The demo: the testbed at albedo 0.8 rendered at equal time by plain free-flight Monte Carlo
// and by the SMC radiance cache (ray control variate, is1_cv2), side by side in a PNG, with
// each image's noise estimated without a reference from two independent half-time renders
// (Var of their average ≈ mean((A - B)²)/4) and the efficiency ratio 1/(Var·time).
//
//   smc-demo [--seconds 15] [--png demo.png] [--width 64] [--threads 1]
#include "image.hpp"
#include "progress.hpp"
#include "renderer.hpp"

#include <CLI/CLI.hpp>

#include <cstdio>

namespace {

struct result {
  render::image average;
  double variance = 0.0;  // per pixel and channel, of the average
  double seconds = 0.0;
  int spp = 0;
};

// Two independent renders (seeds s, s + 1), half the time each.
result render_pair(const render::testbed& scene, render::render_options opt, double seconds,
                   const char* label) {
  render::image half[2];
  result res;
  for (int h = 0; h < 2; ++h) {
    opt.seed = 1000 + std::uint64_t(h);
    render::render_session session(scene, opt);
    render::progress_bar bar(std::string(label) + (h ? " (B)" : " (A)"));
    while (session.seconds() < 0.5 * seconds) {
      session.run_pass();
      bar.update(std::min(1.0, session.seconds() / (0.5 * seconds)),
                 "spp " + std::to_string(session.spp()));
    }
    bar.finish();
    half[h] = session.mean();
    res.seconds += session.seconds();
    res.spp += session.spp();
  }
  res.average = render::image(half[0].width, half[0].height);
  for (std::size_t i = 0; i < half[0].pixels.size(); ++i)
    res.average.pixels[i] = 0.5f * (half[0].pixels[i] + half[1].pixels[i]);
  res.variance = render::mean_squared_difference(half[0], half[1]) / 4.0;
  return res;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"smc-demo: plain Monte Carlo against the SMC radiance cache at equal time"};
  double seconds = 15.0;
  std::string png = "demo.png";
  int width = 64, threads = 1;
  app.add_option("--seconds", seconds, "render time per method")->check(CLI::PositiveNumber);
  app.add_option("--png", png, "side-by-side output");
  app.add_option("--width", width, "image width and height")->check(CLI::Range(8, 1024));
  app.add_option("--threads", threads, "render threads")->check(CLI::Range(1, 64));
  CLI11_PARSE(app, argc, argv);

  render::testbed scene;
  scene.albedo = 0.8f;
  render::render_options mc;
  mc.width = mc.height = width;
  mc.threads = threads;
  mc.strategy = "mc";
  mc.integrator.kind = render::estimator_kind::free_flight;
  render::render_options smc_opt = mc;
  smc_opt.strategy = "is1_cv2";
  smc_opt.integrator.kind = render::estimator_kind::ray_cv;
  smc_opt.integrator.defensive = 0.1f;
  smc_opt.cache.threshold = 256.0;

  std::printf("testbed, albedo 0.8, %dx%d, %.0f s per method (two independent halves each)\n",
              width, width, seconds);
  const result a = render_pair(scene, mc, seconds, "free-flight mc     ");
  const result b = render_pair(scene, smc_opt, seconds, "ray-cv is1_cv2     ");
  render::write_png(render::enlarge(render::side_by_side({a.average, b.average}, 2), 4), png);

  const double eff_a = 1.0 / (a.variance * a.seconds), eff_b = 1.0 / (b.variance * b.seconds);
  std::printf("\n%-28s %8s %10s %12s %12s\n", "method", "spp", "seconds", "variance", "efficiency");
  std::printf("%-28s %8d %10.2f %12.3e %12.3e\n", "free-flight MC (is0_cv0)", a.spp, a.seconds,
              a.variance, eff_a);
  std::printf("%-28s %8d %10.2f %12.3e %12.3e\n", "ray-cv SMC (is1_cv2)", b.spp, b.seconds,
              b.variance, eff_b);
  std::printf("\nefficiency ratio (SMC / MC at equal time): %.1fx   (left: MC, right: SMC) -> %s\n",
              eff_b / eff_a, png.c_str());
  return 0;
}
