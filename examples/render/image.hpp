// An RGB float image with PFM input/output (scenes.md: "PF", little-endian scale -1, rows
// bottom to top) and tone-mapped sRGB PNG output through libpng.
#pragma once

#include <glm/vec3.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace render {

struct image {
  int width = 0, height = 0;
  std::vector<glm::vec3> pixels;  // row-major from the top-left

  image() = default;
  image(int w, int h)
      : width(w), height(h), pixels(std::size_t(w) * std::size_t(h), glm::vec3(0.0f)) {}
  glm::vec3& at(int x, int y) {
    return pixels[std::size_t(y) * std::size_t(width) + std::size_t(x)];
  }
  const glm::vec3& at(int x, int y) const {
    return pixels[std::size_t(y) * std::size_t(width) + std::size_t(x)];
  }
};

// Throws std::runtime_error with the file name on failure.
void write_pfm(const image& img, const std::string& path);
image read_pfm(const std::string& path);
// Linear RGB × exposure, clamped, sRGB-encoded, 8 bits.
void write_png(const image& img, const std::string& path, float exposure = 1.0f);
// Each pixel repeated k × k times (for looking at small renders).
image enlarge(const image& img, int k);
// Images side by side with a gap (equal heights), and one above the other.
image side_by_side(const std::vector<image>& images, int gap = 4);
image stacked(const std::vector<image>& images, int gap = 4);
// |a - b| per pixel (mean over channels) × gain, as grey: an error image a person can see.
image error_image(const image& a, const image& b, float gain);

// A reference image with its per-pixel standard error (scenes.md's error metric).
struct reference {
  image mean, standard_error;  // standard_error may be empty (no noise to remove)
  double noise_mse = 0.0;      // mean over pixels and channels of standard_error²
  // sqrt(max(0, mean((img - ref)²) - noise_mse)): the RMSE with the reference's noise removed.
  double rmse(const image& img) const;
};
// Reads PATH (a .pfm) and PATH's "_stderr.pfm" sibling if it exists.
reference load_reference(const std::string& path);

}  // namespace render
