#include "image.hpp"

#include <png.h>

#include <algorithm>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>
#include <stdexcept>

namespace render {

namespace {
bool little_endian() {
  const std::uint16_t one = 1;
  unsigned char b;
  std::memcpy(&b, &one, 1);
  return b == 1;
}
float swap_bytes(float v) {
  unsigned char b[4];
  std::memcpy(b, &v, 4);
  std::swap(b[0], b[3]);
  std::swap(b[1], b[2]);
  std::memcpy(&v, b, 4);
  return v;
}
unsigned char srgb8(float linear) {
  const float c = linear > 0.0f ? (linear < 1.0f ? linear : 1.0f) : 0.0f;
  const float s = c <= 0.0031308f ? 12.92f * c : 1.055f * std::pow(c, 1.0f / 2.4f) - 0.055f;
  return static_cast<unsigned char>(std::lround(s * 255.0f));
}
}  // namespace

void write_pfm(const image& img, const std::string& path) {
  std::ofstream out(path, std::ios::binary);
  if (!out) throw std::runtime_error("cannot write " + path);
  out << "PF\n" << img.width << " " << img.height << "\n-1.0\n";
  const bool swap = !little_endian();
  std::vector<float> row(std::size_t(img.width) * 3);
  for (int y = img.height - 1; y >= 0; --y) {  // PFM: bottom row first
    for (int x = 0; x < img.width; ++x)
      for (int c = 0; c < 3; ++c) {
        const float v = img.at(x, y)[c];
        row[std::size_t(x) * 3 + std::size_t(c)] = swap ? swap_bytes(v) : v;
      }
    out.write(reinterpret_cast<const char*>(row.data()),
              std::streamsize(row.size() * sizeof(float)));
  }
  if (!out) throw std::runtime_error("error writing " + path);
}

image read_pfm(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + path);
  std::string magic;
  int w = 0, h = 0;
  double scale = 0.0;
  in >> magic >> w >> h >> scale;
  in.get();  // the single whitespace after the scale
  if (magic != "PF" || w <= 0 || h <= 0 || w > 1 << 16 || h > 1 << 16 || scale == 0.0)
    throw std::runtime_error(path + ": not an RGB PFM file");
  const bool swap = (scale < 0.0) != little_endian();
  image img(w, h);
  std::vector<float> row(std::size_t(w) * 3);
  for (int y = h - 1; y >= 0; --y) {
    in.read(reinterpret_cast<char*>(row.data()), std::streamsize(row.size() * sizeof(float)));
    if (!in) throw std::runtime_error(path + ": truncated PFM data");
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c) {
        const float v = row[std::size_t(x) * 3 + std::size_t(c)];
        img.at(x, y)[c] = swap ? swap_bytes(v) : v;
      }
  }
  return img;
}

void write_png(const image& img, const std::string& path, float exposure) {
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> file(std::fopen(path.c_str(), "wb"),
                                                       &std::fclose);
  if (!file) throw std::runtime_error("cannot write " + path);
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png ? png_create_info_struct(png) : nullptr;
  if (!png || !info) {
    png_destroy_write_struct(&png, &info);
    throw std::runtime_error("libpng: out of memory");
  }
  std::vector<unsigned char> rgb(std::size_t(img.width) * std::size_t(img.height) * 3);
  for (std::size_t i = 0; i < img.pixels.size(); ++i)
    for (int c = 0; c < 3; ++c) rgb[i * 3 + std::size_t(c)] = srgb8(img.pixels[i][c] * exposure);
  std::vector<png_bytep> rows(std::size_t(img.height));
  for (int y = 0; y < img.height; ++y)
    rows[std::size_t(y)] = &rgb[std::size_t(y) * std::size_t(img.width) * 3];
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    throw std::runtime_error("libpng: error writing " + path);
  }
  png_init_io(png, file.get());
  png_set_IHDR(png, info, png_uint_32(img.width), png_uint_32(img.height), 8, PNG_COLOR_TYPE_RGB,
               PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_set_sRGB(png, info, PNG_sRGB_INTENT_PERCEPTUAL);
  png_write_info(png, info);
  png_write_image(png, rows.data());
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
}

image enlarge(const image& img, int k) {
  image out(img.width * k, img.height * k);
  for (int y = 0; y < out.height; ++y)
    for (int x = 0; x < out.width; ++x) out.at(x, y) = img.at(x / k, y / k);
  return out;
}

namespace {
// Images in a row (horizontal) or a column, with a gap, aligned at the top-left.
image tile(const std::vector<image>& images, int gap, bool horizontal) {
  int along = 0, across = 0;
  for (const auto& im : images) {
    along += (horizontal ? im.width : im.height) + (along ? gap : 0);
    across = std::max(across, horizontal ? im.height : im.width);
  }
  image out(horizontal ? along : across, horizontal ? across : along);
  int at = 0;
  for (const auto& im : images) {
    for (int y = 0; y < im.height; ++y)
      for (int x = 0; x < im.width; ++x)
        out.at(horizontal ? at + x : x, horizontal ? y : at + y) = im.at(x, y);
    at += (horizontal ? im.width : im.height) + gap;
  }
  return out;
}
}  // namespace

image side_by_side(const std::vector<image>& images, int gap) { return tile(images, gap, true); }
image stacked(const std::vector<image>& images, int gap) { return tile(images, gap, false); }

image error_image(const image& a, const image& b, float gain) {
  if (a.width != b.width || a.height != b.height)
    throw std::runtime_error("error_image: image sizes differ");
  image out(a.width, a.height);
  for (std::size_t i = 0; i < a.pixels.size(); ++i) {
    const glm::vec3 d = a.pixels[i] - b.pixels[i];
    const float e = gain * (std::abs(d.x) + std::abs(d.y) + std::abs(d.z)) / 3.0f;
    out.pixels[i] = glm::vec3(e);
  }
  return out;
}

double reference::rmse(const image& img) const {
  if (img.width != mean.width || img.height != mean.height)
    throw std::runtime_error("reference: image sizes differ");
  double s = 0.0;
  for (std::size_t i = 0; i < img.pixels.size(); ++i)
    for (int c = 0; c < 3; ++c) {
      const double d = double(img.pixels[i][c]) - double(mean.pixels[i][c]);
      s += d * d;
    }
  const double mse = s / (3.0 * double(img.pixels.size()));
  if (!(mse >= 0.0)) return mse;  // NaN pixels: NaN, never a perfect score
  return std::sqrt(std::max(0.0, mse - noise_mse));
}

reference load_reference(const std::string& path) {
  reference ref;
  ref.mean = read_pfm(path);
  std::string stem = path;
  if (stem.size() > 4 && stem.compare(stem.size() - 4, 4, ".pfm") == 0)
    stem.resize(stem.size() - 4);
  if (std::ifstream(stem + "_stderr.pfm")) {
    ref.standard_error = read_pfm(stem + "_stderr.pfm");
    for (const auto& p : ref.standard_error.pixels)
      ref.noise_mse += (double(p.x) * p.x + double(p.y) * p.y + double(p.z) * p.z) / 3.0;
    ref.noise_mse /= double(ref.standard_error.pixels.size());
  }
  return ref;
}

}  // namespace render
