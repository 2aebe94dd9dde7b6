// A heterogeneous medium of the reference renderer (docs/method.md, "Heterogeneous media"):
// σ_t(x) = σ_scale·d(x) over the medium's box, with d ≥ 0 piecewise constant on a voxel grid
// (a voxel's value holds over its whole cube: the optical depth along any ray is then an
// exact sum over the voxels it crosses, which the ray control variate needs). The albedo is
// constant (scene.hpp). Voxels are grouped into macro cells of macro_size³ whose maxima are
// the majorants of the trackers:
//   sample_collision  delta tracking (Woodcock): tentative collisions at the macro cell's
//                     majorant σ̄, real with probability σ(x)/σ̄ — the free-flight distance;
//   ratio_transmittance  ratio tracking (Novák et al. 2014): T = Π (1 - σ(x_i)/σ̄) over the
//                     tentative collisions — an unbiased transmittance (shadow rays);
//   for_each_run      the exact runs of constant σ along a ray (3D-DDA, empty macro cells
//                     as one run): pieces for smc::ray_estimator, and the exact transmittance;
//   run_at            the run through one point: the local σ of a ray-marching step.
// Restarting the exponential at every macro-cell boundary is exact (the tentative collisions
// are a Poisson process of piecewise-constant rate).
#pragma once

#include "ray.hpp"

#include <smc/octree.hpp>
#include <smc/random.hpp>

#include <glm/geometric.hpp>
#include <glm/vec3.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

namespace render {

class voxel_medium {
 public:
  static constexpr int macro_size = 8;  // voxels per macro cell along each axis

  // values: res.x·res.y·res.z densities, x fastest; each finite and ≥ 0 (else throws).
  voxel_medium(const smc::aabb& box, glm::ivec3 res, std::vector<float> values, float sigma_scale)
      : box_(box), res_(res), d_(std::move(values)) {
    if (!box.valid()) throw std::invalid_argument("voxel medium: empty box");
    if (res.x < 1 || res.y < 1 || res.z < 1 || res.x > 1024 || res.y > 1024 || res.z > 1024)
      throw std::invalid_argument("voxel medium: resolution must be 1 … 1024 per axis");
    if (d_.size() != std::size_t(res.x) * std::size_t(res.y) * std::size_t(res.z))
      throw std::invalid_argument("voxel medium: " + std::to_string(d_.size()) +
                                  " values for a grid of " + std::to_string(res.x) + "x" +
                                  std::to_string(res.y) + "x" + std::to_string(res.z));
    if (!(sigma_scale >= 0.0f) || !std::isfinite(sigma_scale))
      throw std::invalid_argument("voxel medium: sigma_t must be finite and >= 0");
    const float diagonal = glm::length(box.upper - box.lower);
    for (float& v : d_) {
      if (!(v >= 0.0f) || !std::isfinite(v))
        throw std::invalid_argument("voxel medium: densities must be finite and >= 0");
      v *= sigma_scale;  // stored as σ_t
      // an optical depth beyond 1e6 across the box would stall the trackers' float steps
      if (!(v * diagonal <= 1e6f))
        throw std::invalid_argument(
            "voxel medium: sigma_t x density x box diagonal must be <= 1e6");
    }
    cell_ = (box.upper - box.lower) / glm::vec3(res);
    macro_res_ = (res + (macro_size - 1)) / macro_size;
    macro_cell_ = cell_ * float(macro_size);
    min_cell_ = std::min(cell_.x, std::min(cell_.y, cell_.z));
    macro_.assign(std::size_t(macro_res_.x) * std::size_t(macro_res_.y) * std::size_t(macro_res_.z),
                  0.0f);
    for (int z = 0; z < res.z; ++z)
      for (int y = 0; y < res.y; ++y)
        for (int x = 0; x < res.x; ++x) {
          float& m = macro_[macro_index({x / macro_size, y / macro_size, z / macro_size})];
          m = std::max(m, d_[index({x, y, z})]);
        }
    for (float m : macro_) max_sigma_ = std::max(max_sigma_, m);
  }

  const smc::aabb& box() const { return box_; }
  glm::ivec3 resolution() const { return res_; }
  float max_sigma() const { return max_sigma_; }
  float sigma_at_voxel(glm::ivec3 v) const { return d_[index(v)]; }
  // σ_t(x): 0 outside the box.
  float sigma_at(const glm::vec3& x) const {
    if (!box_.contains(x)) return 0.0f;
    return d_[index(voxel_of(x, {0, 0, 0}, res_ - 1))];
  }

  // f(t_a, t_b, σ) for the consecutive runs of constant σ covering [t0, t1] of r (r.d unit,
  // [t0, t1] inside the box): adjacent voxels of equal σ are merged, empty macro cells are one
  // run each.
  template <typename F>
  void for_each_run(const ray& r, float t0, float t1, F&& f) const {
    float run_start = t0, run_sigma = -1.0f;  // -1: no run yet
    auto visit = [&](float ta, float sigma) {
      if (sigma == run_sigma) return;
      if (run_sigma >= 0.0f) f(run_start, ta, run_sigma);
      run_start = ta;
      run_sigma = sigma;
    };
    walk(r, t0, t1, macro_cell_, {0, 0, 0}, macro_res_ - 1, [&](float ma, float mb, glm::ivec3 m) {
      if (!(macro_[macro_index(m)] > 0.0f)) {
        visit(ma, 0.0f);
      } else {
        const glm::ivec3 lo = m * macro_size, hi = glm::min(lo + macro_size, res_) - 1;
        voxel_walk(r, ma, mb, lo, hi, visit);
      }
      return true;
    });
    if (run_sigma >= 0.0f) f(run_start, t1, run_sigma);
  }

  // e^{-∫σ} over [t0, t1] of r, exact (the voxel runs).
  float exact_transmittance(const ray& r, float t0, float t1) const {
    double tau = 0.0;
    for_each_run(r, t0, t1, [&](float a, float b, float s) { tau += double(s) * double(b - a); });
    return float(std::exp(-tau));
  }

  // Delta tracking on [t0, t1]: the first real collision's t, or +∞ if the ray leaves.
  float sample_collision(const ray& r, float t0, float t1, smc::pcg32& rng) const {
    float hit = std::numeric_limits<float>::infinity();
    track(r, t0, t1, rng, [&](float t, float real) {
      if (!(rng.next_float() < real)) return true;  // a null collision: go on
      hit = t;
      return false;
    });
    return hit;
  }

  // Ratio tracking on [t0, t1]: an unbiased estimate of the transmittance, in [0, 1].
  float ratio_transmittance(const ray& r, float t0, float t1, smc::pcg32& rng) const {
    float T = 1.0f;
    track(r, t0, t1, rng, [&](float, float real) {
      T *= 1.0f - real;
      return T > 0.0f;
    });
    return T;
  }

  // The run of constant σ through r(t), t inside the box: σ and where it ends (≤ t1, > t);
  // an empty macro cell is one run.
  struct local_run {
    float sigma;
    float t_end;
  };
  local_run run_at(const ray& r, float t, float t1) const {
    // the voxel ahead of t: a run that ends at t (rounding) must not be found again
    const glm::vec3 x = r.o + (t + 1e-4f * min_cell_) * r.d;
    const glm::ivec3 m = macro_of(x);
    if (!(macro_[macro_index(m)] > 0.0f)) {
      const glm::vec3 lo = box_.lower + glm::vec3(m) * macro_cell_;
      return {0.0f, advance(t, t1, exit_of(r, lo, lo + macro_cell_))};
    }
    const glm::ivec3 v = voxel_of(x, {0, 0, 0}, res_ - 1);
    const glm::vec3 lo = box_.lower + glm::vec3(v) * cell_;
    return {d_[index(v)], advance(t, t1, exit_of(r, lo, lo + cell_))};
  }

 private:
  // σ at x, x in macro cell m (clamped into it: never above its majorant).
  float sigma_in(glm::ivec3 m, const glm::vec3& x) const {
    const glm::ivec3 lo = m * macro_size, hi = glm::min(lo + macro_size, res_) - 1;
    return d_[index(voxel_of(x, lo, hi))];
  }
  std::size_t index(glm::ivec3 v) const {
    return (std::size_t(v.z) * std::size_t(res_.y) + std::size_t(v.y)) * std::size_t(res_.x) +
           std::size_t(v.x);
  }
  std::size_t macro_index(glm::ivec3 m) const {
    return (std::size_t(m.z) * std::size_t(macro_res_.y) + std::size_t(m.y)) *
               std::size_t(macro_res_.x) +
           std::size_t(m.x);
  }
  glm::ivec3 voxel_of(const glm::vec3& x, glm::ivec3 lo, glm::ivec3 hi) const {
    return cell_of(x, cell_, lo, hi);
  }
  glm::ivec3 macro_of(const glm::vec3& x) const {
    return cell_of(x, macro_cell_, {0, 0, 0}, macro_res_ - 1);
  }
  glm::ivec3 cell_of(const glm::vec3& x, const glm::vec3& size, glm::ivec3 lo,
                     glm::ivec3 hi) const {
    glm::ivec3 c;
    for (int a = 0; a < 3; ++a) {
      const float f = std::floor((x[a] - box_.lower[a]) / size[a]);
      const int i = f < -1.0f ? -1 : (f > 4096.0f ? 4096 : int(f));
      c[a] = std::clamp(i, lo[a], hi[a]);
    }
    return c;
  }
  // Where r leaves the cell [lo, hi] (the smallest exit over the axes).
  static float exit_of(const ray& r, const glm::vec3& lo, const glm::vec3& hi) {
    float t = std::numeric_limits<float>::infinity();
    for (int a = 0; a < 3; ++a) {
      if (r.d[a] > 0.0f) t = std::min(t, (hi[a] - r.o[a]) / r.d[a]);
      if (r.d[a] < 0.0f) t = std::min(t, (lo[a] - r.o[a]) / r.d[a]);
    }
    return t;
  }
  // A run's end: after t (rounding can put a cell's exit at t), at most t1.
  static float advance(float t, float t1, float t_exit) {
    const float tiny = 1e-6f * std::max(1.0f, std::abs(t));
    return std::min(t1, std::max(t_exit, t + tiny));
  }

  // The tentative collisions on [t0, t1] at the macro cells' majorants σ̄ (the exponential
  // restarted at each cell boundary): at(t, σ(x)/σ̄) in order, until it returns false.
  template <typename At>
  void track(const ray& r, float t0, float t1, smc::pcg32& rng, At&& at) const {
    walk(r, t0, t1, macro_cell_, {0, 0, 0}, macro_res_ - 1, [&](float ma, float mb, glm::ivec3 m) {
      const float majorant = macro_[macro_index(m)];
      if (!(majorant > 0.0f)) return true;
      for (float t = ma;;) {
        t -= std::log1p(-rng.next_float()) / majorant;
        if (!(t < mb)) return true;
        if (!at(t, sigma_in(m, r.o + t * r.d) / majorant)) return false;
      }
    });
  }

  // A 3D-DDA's state (Amanatides & Woo 1987) in cell c of a grid of cells `size` from `lower`:
  // where r crosses the next cell face along each axis, and by how much it moves per cell.
  struct dda {
    glm::ivec3 c, step;
    glm::vec3 t_next, t_delta;
    dda(const glm::vec3& lower, const ray& r, const glm::vec3& size, glm::ivec3 cell) : c(cell) {
      for (int a = 0; a < 3; ++a) {
        step[a] = r.d[a] > 0.0f ? 1 : (r.d[a] < 0.0f ? -1 : 0);
        if (step[a] == 0) {
          t_next[a] = std::numeric_limits<float>::infinity();
          t_delta[a] = 0.0f;
          continue;
        }
        const float face = lower[a] + float(c[a] + (step[a] > 0 ? 1 : 0)) * size[a];
        t_next[a] = (face - r.o[a]) / r.d[a];
        t_delta[a] = float(step[a]) * size[a] / r.d[a];
      }
    }
    // The axis whose face r crosses first.
    int axis() const {
      return t_next.x < t_next.y ? (t_next.x < t_next.z ? 0 : 2) : (t_next.y < t_next.z ? 1 : 2);
    }
  };

  // The voxels [lo, hi] that r crosses on [ta, tb] (tb > ta), in order: visit(t_entry, σ). The
  // DDA of walk(), specialised for the runs (incremental index, no per-voxel callback object).
  template <typename Visit>
  void voxel_walk(const ray& r, float ta, float tb, glm::ivec3 lo, glm::ivec3 hi,
                  Visit& visit) const {
    dda w(box_.lower, r, cell_, voxel_of(r.o + ta * r.d, lo, hi));
    const std::ptrdiff_t stride[3] = {1, std::ptrdiff_t(res_.x),
                                      std::ptrdiff_t(res_.x) * std::ptrdiff_t(res_.y)};
    std::ptrdiff_t idx = std::ptrdiff_t(index(w.c));
    for (float t = ta;;) {
      const int a = w.axis();
      const float t_out = w.t_next[a] < tb ? w.t_next[a] : tb;
      if (t_out > t) {
        visit(t, d_[std::size_t(idx)]);
        t = t_out;
      }
      if (!(t < tb)) return;
      w.c[a] += w.step[a];
      if (w.c[a] < lo[a] || w.c[a] > hi[a]) return;  // rounding: the rest is this cell's
      idx += w.step[a] * stride[a];
      w.t_next[a] += w.t_delta[a];
    }
  }

  // 3D-DDA (Amanatides & Woo 1987) over the cells [lo, hi] of a grid of cells `size` from the
  // box's lower corner: visit(t_a, t_b, cell) for the cells r crosses on [t0, t1], in order,
  // until visit returns false.
  template <typename Visit>
  void walk(const ray& r, float t0, float t1, const glm::vec3& size, glm::ivec3 lo, glm::ivec3 hi,
            Visit&& visit) const {
    if (!(t1 > t0)) return;
    dda w(box_.lower, r, size, cell_of(r.o + t0 * r.d, size, lo, hi));
    glm::ivec3& c = w.c;
    float t = t0;
    for (;;) {
      const int a = w.axis();
      const float t_out = std::min(w.t_next[a], t1);
      if (t_out > t && !visit(t, t_out, c)) return;
      t = std::max(t, t_out);
      if (!(t < t1)) return;
      c[a] += w.step[a];
      if (c[a] < lo[a] || c[a] > hi[a]) {
        // rounding left the range before t1: the rest lies in the last cell's neighbour
        // (outside), whose σ is that of the clamped cell
        c[a] = std::clamp(c[a], lo[a], hi[a]);
        visit(t, t1, c);
        return;
      }
      w.t_next[a] += w.t_delta[a];
    }
  }

  smc::aabb box_;
  glm::ivec3 res_;
  std::vector<float> d_;  // σ_t per voxel
  glm::vec3 cell_;
  glm::ivec3 macro_res_;
  glm::vec3 macro_cell_;
  float min_cell_;
  std::vector<float> macro_;  // the majorant σ̄ of each macro cell
  float max_sigma_ = 0.0f;
};

// The procedural cloud of the `cloud` scene (docs/scenes.md): fBm value noise (lattice values
// from a hash of the cell, smoothstep-interpolated, 5 octaves) carved by a flattened ellipsoid,
// in [0, 1]. res³ voxels over [-1, 1]³, x fastest.
std::vector<float> procedural_cloud(int res, std::uint32_t seed);

// A NanoVDB float grid (libnanovdb-dev): the grid named `grid` (empty: the first) of the file,
// densely sampled over its active index box, which is stretched over the medium's box.
// Throws std::runtime_error on unreadable files, non-float grids, empty or too large boxes.
struct voxel_data {
  glm::ivec3 resolution;
  std::vector<float> values;
};
voxel_data read_nanovdb(const std::string& path, const std::string& grid);
// Writes values (x fastest) as a NanoVDB float fog volume named `grid` (the tests' files).
void write_nanovdb(const std::string& path, const std::string& grid, const voxel_data& data);

}  // namespace render
