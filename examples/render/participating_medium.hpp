// The medium inside the world's box as the transports see it (in the spirit of pbrt-v4's
// Medium): homogeneous (σ_t constant, everything in closed form) or a voxel grid
// (medium.hpp: delta and ratio tracking, exact runs). One interface, so that a transport
// asks the medium instead of branching on its kind (docs/method.md, "Heterogeneous media").
#pragma once

#include "medium.hpp"
#include "ray.hpp"

#include <smc/random.hpp>

#include <cmath>

namespace render {

class participating_medium {
 public:
  using run = voxel_medium::local_run;  // σ over [t, t_end)

  // voxels: null for a homogeneous medium of extinction sigma_t.
  participating_medium(float sigma_t, const voxel_medium* voxels)
      : sigma_t_(sigma_t), voxels_(voxels) {}

  bool homogeneous() const { return voxels_ == nullptr; }
  // σ_t of a homogeneous medium (the scale of the densities of a voxel one).
  float sigma_t() const { return sigma_t_; }

  // The free-flight distance along r from t0: analog, or delta tracking (+∞ or beyond t1: no
  // collision before the medium ends).
  float sample_collision(const ray& r, float t0, float t1, smc::pcg32& rng) const {
    if (voxels_) return voxels_->sample_collision(r, t0, t1, rng);
    return t0 - std::log1p(-rng.next_float()) / sigma_t_;
  }
  // e^{-∫σ_t} over [t0, t1] (t1 > t0), exact.
  float exact_transmittance(const ray& r, float t0, float t1) const {
    if (voxels_) return voxels_->exact_transmittance(r, t0, t1);
    return std::exp(-sigma_t_ * (t1 - t0));
  }
  // The same, unbiased: exact, or ratio tracking.
  float transmittance(const ray& r, float t0, float t1, smc::pcg32& rng) const {
    if (voxels_) return voxels_->ratio_transmittance(r, t0, t1, rng);
    return std::exp(-sigma_t_ * (t1 - t0));
  }
  // The run of constant σ through r(t), t < t1 (a ray-marching step's local σ).
  run run_at(const ray& r, float t, float t1) const {
    if (voxels_) return voxels_->run_at(r, t, t1);
    return {sigma_t_, t1};
  }
  // f(t_a, t_b, σ) for the runs of constant σ covering [t0, t1], in order (one run when
  // homogeneous): the pieces of a ray-cv segment.
  template <typename F>
  void for_each_run(const ray& r, float t0, float t1, F&& f) const {
    if (voxels_) return voxels_->for_each_run(r, t0, t1, f);
    f(t0, t1, sigma_t_);
  }

 private:
  float sigma_t_;
  const voxel_medium* voxels_;
};

}  // namespace render
