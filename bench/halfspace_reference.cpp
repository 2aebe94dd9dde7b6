// smc-halfspace-reference: the half-space scene's exact image (scene.hpp, `halfspace`;
// chandrasekhar.hpp), each pixel Chandrasekhar's exit radiance averaged over a 4 × 4 grid of
// its camera rays' exit cosines: a noise-free reference for smc-equal-time and smc-render
// --reference (docs/results.md, "Deep media").
//
//   smc-halfspace-reference --albedo 0.99 --mu 1 --width 16 --output ref.pfm
#include "chandrasekhar.hpp"
#include "image.hpp"
#include "scene.hpp"

#include <CLI/CLI.hpp>

#include <cstdio>
#include <exception>

int main(int argc, char** argv) {
  CLI::App app{"smc-halfspace-reference: the half-space's closed-form image"};
  float albedo = 0.99f, mu = 1.0f;
  int width = 16, height = 0;
  std::string output;
  app.add_option("--albedo", albedo, "single-scattering albedo")->check(CLI::Range(0.0f, 1.0f));
  app.add_option("--mu", mu, "the view's exit cosine (1: straight down)")
      ->check(CLI::Range(0.05f, 1.0f));
  app.add_option("--width", width, "image width")->check(CLI::Range(1, 16384));
  app.add_option("--height", height, "image height (default: the width)")
      ->check(CLI::Range(0, 16384));
  app.add_option("--output", output, "PFM output")->required();
  CLI11_PARSE(app, argc, argv);
  try {
    if (height == 0) height = width;
    const render::world scene = render::world::halfspace(albedo, mu);
    const render::camera cam(scene.camera, width, height);
    const render::chandrasekhar_h h(albedo);
    render::image img(width, height);
    const int n = 4;
    double sum = 0.0;
    for (int y = 0; y < height; ++y)
      for (int x = 0; x < width; ++x) {
        double I = 0.0;
        for (int j = 0; j < n; ++j)
          for (int i = 0; i < n; ++i) {
            const render::ray r = cam.generate(x, y, (float(i) + 0.5f) / n, (float(j) + 0.5f) / n);
            I += h.exit_radiance(double(-r.d.z)) / (n * n);
          }
        img.at(x, y) = glm::vec3(float(I));
        sum += I;
      }
    render::write_pfm(img, output);
    std::printf("albedo %g, mu %g: image mean %.6f (I(mu) = %.6f)\n", double(albedo), double(mu),
                sum / (double(width) * height), h.exit_radiance(double(mu)));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "smc-halfspace-reference: %s\n", e.what());
    return 1;
  }
  return 0;
}
