// Chandrasekhar's H function of isotropic scattering (Radiative Transfer, 1950, ch. V): the
// exact radiance leaving the half-space scene (scene.hpp, `halfspace`). Under a uniform sky of
// radiance 1 a semi-infinite, isotropically scattering medium of albedo α sends back
//   I(μ) = 1 − √(1 − α)·H(μ)   at exit cosine μ,
// H the solution of 1/H(μ) = √(1 − α) + (α/2)·∫_0^1 μ' H(μ') / (μ + μ') dμ'.
// Solved by damped fixed-point iteration on Gauss-Legendre nodes of [0, 1] (the integrand is
// smooth for μ > 0), then evaluated at any μ through the equation itself.
#pragma once

#include <cmath>
#include <cstddef>
#include <stdexcept>
#include <vector>

namespace render {

class chandrasekhar_h {
 public:
  // albedo in [0, 1]; nodes: the quadrature's order.
  explicit chandrasekhar_h(double albedo, std::size_t nodes = 64) : albedo_(albedo) {
    if (!(albedo >= 0.0 && albedo <= 1.0)) throw std::invalid_argument("albedo must be in [0, 1]");
    gauss_legendre(nodes);
    h_.assign(nodes, 1.0);
    std::vector<double> next(nodes);
    for (int it = 0; it < 1000000; ++it) {
      double change = 0.0;
      for (std::size_t i = 0; i < nodes; ++i) {
        next[i] = 0.5 * (h_[i] + at_nodes(mu_[i]));  // damped: the map alone oscillates at α = 1
        change = std::fmax(change, std::fabs(next[i] - h_[i]));
      }
      h_.swap(next);
      if (change < 1e-14) return;
    }
    throw std::runtime_error("chandrasekhar_h: the iteration did not converge");
  }

  // H(μ), μ in [0, 1].
  double operator()(double mu) const { return at_nodes(mu); }
  // The half-space's exit radiance under a unit sky at exit cosine μ.
  double exit_radiance(double mu) const { return 1.0 - std::sqrt(1.0 - albedo_) * (*this)(mu); }

 private:
  double at_nodes(double mu) const {
    double sum = 0.0;
    for (std::size_t j = 0; j < mu_.size(); ++j) sum += w_[j] * mu_[j] * h_[j] / (mu + mu_[j]);
    return 1.0 / (std::sqrt(1.0 - albedo_) + 0.5 * albedo_ * sum);
  }
  // Nodes and weights on [0, 1] (Newton on the Legendre polynomial's roots).
  void gauss_legendre(std::size_t n) {
    mu_.resize(n);
    w_.resize(n);
    const double pi = 3.14159265358979323846;
    for (std::size_t i = 0; i < n; ++i) {
      double x = std::cos(pi * (double(i) + 0.75) / (double(n) + 0.5)), dp = 1.0;
      for (int it = 0; it < 100; ++it) {
        double p0 = 1.0, p1 = x;
        for (std::size_t k = 2; k <= n; ++k) {
          const double p2 = ((2.0 * double(k) - 1.0) * x * p1 - (double(k) - 1.0) * p0) / double(k);
          p0 = p1;
          p1 = p2;
        }
        dp = double(n) * (x * p1 - p0) / (x * x - 1.0);
        const double dx = p1 / dp;
        x -= dx;
        if (std::fabs(dx) < 1e-16) break;
      }
      mu_[i] = 0.5 * (1.0 - x);
      w_[i] = 1.0 / ((1.0 - x * x) * dp * dp);  // 2/((1-x²)P'²) on [-1, 1], halved
    }
  }

  double albedo_;
  std::vector<double> mu_, w_, h_;
};

}  // namespace render
