// The demo: the test-bed at albedo 0.8 rendered for the same wall time by plain free-flight
// Monte Carlo and by the SMC radiance cache (smc-render's defaults: ray control variate,
// is1_cv2), each compared with the long plain-MC reference in docs/data/ref (2^20 samples per
// pixel). It prints both errors, the MSE ratio at equal time, and writes a PNG a person can
// read: top row the two renders and the reference, bottom row each render's error against
// the reference magnified (|I - ref| × gain, grey), enlarged 4×.
//
//   smc-demo [--seconds 10] [--png demo.png] [--threads 2] [--reference REF.pfm] [--gain 25]
#include "image.hpp"
#include "progress.hpp"
#include "renderer.hpp"

#include <CLI/CLI.hpp>

#include <cmath>
#include <cstdio>

#ifndef SMC_DEMO_REFERENCE
#define SMC_DEMO_REFERENCE "docs/data/ref/ref_albedo0.8_64_spp1048576.pfm"
#endif

namespace {

struct result {
  render::image img;
  double seconds = 0.0, rmse = 0.0;
  int spp = 0;
};

result render_for(const render::world& scene, const render::render_options& opt, double seconds,
                  const render::reference& ref, const char* label) {
  render::render_session session(scene, opt);
  render::progress_bar bar(label);
  while (session.seconds() < seconds) {
    session.run_pass();
    bar.update(std::min(1.0, session.seconds() / seconds), "spp " + std::to_string(session.spp()));
  }
  bar.finish();
  result r;
  r.img = session.mean();
  r.seconds = session.seconds();
  r.spp = session.spp();
  r.rmse = ref.rmse(r.img);
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"smc-demo: plain Monte Carlo against the SMC radiance cache at equal time"};
  double seconds = 10.0;
  std::string png = "demo.png", reference = SMC_DEMO_REFERENCE;
  int threads = 2;
  float gain = 25.0f;
  app.add_option("--seconds", seconds, "render time per method")->check(CLI::PositiveNumber);
  app.add_option("--png", png, "the side-by-side picture");
  app.add_option("--threads", threads, "render threads")->check(CLI::Range(1, 64));
  app.add_option("--reference", reference, "the reference PFM (64 x 64, albedo 0.8)")
      ->check(CLI::ExistingFile);
  app.add_option("--gain", gain, "magnification of the error images")->check(CLI::PositiveNumber);
  CLI11_PARSE(app, argc, argv);

  try {
    const render::reference ref = render::load_reference(reference);
    render::world scene;
    scene.albedo = 0.8f;
    render::render_options mc;  // 64 × 64, as the reference
    mc.threads = threads;
    mc.strategy = "mc";
    mc.integrator.kind = render::estimator_kind::free_flight;
    render::render_options cached;  // smc-render's defaults
    cached.threads = threads;

    std::printf("testbed, albedo 0.8, 64x64, %.0f s per method on %d thread(s)\n", seconds,
                threads);
    const result a = render_for(scene, mc, seconds, ref, "plain MC (free flight)");
    const result b = render_for(scene, cached, seconds, ref, "SMC cache (ray-cv, is1_cv2)");
    const render::image top = render::side_by_side({a.img, b.img, ref.mean}, 2);
    const render::image bottom = render::side_by_side(
        {render::error_image(a.img, ref.mean, gain), render::error_image(b.img, ref.mean, gain)},
        2);
    render::write_png(render::enlarge(render::stacked({top, bottom}, 2), 4), png);

    std::printf("\n%-30s %8s %9s %12s\n", "method", "spp", "seconds", "RMSE");
    std::printf("%-30s %8d %9.2f %12.3e\n", "plain MC (free flight)", a.spp, a.seconds, a.rmse);
    std::printf("%-30s %8d %9.2f %12.3e\n", "SMC cache (ray-cv, is1_cv2)", b.spp, b.seconds,
                b.rmse);
    const double ratio = (a.rmse * a.rmse) / (b.rmse * b.rmse) * (a.seconds / b.seconds);
    std::printf("\nMSE ratio at equal time (MC / SMC): %.1fx\n", ratio);
    std::printf("%s: top row MC, SMC, reference; bottom row |error| x %.0f of MC and SMC\n",
                png.c_str(), double(gain));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "smc-demo: %s\n", e.what());
    return 1;
  }
  return 0;
}
