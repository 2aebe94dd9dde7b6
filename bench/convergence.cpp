// Order-of-convergence study: RMSE of the in-scatter estimate vs the
// number of samples N (×4 steps) for the six strategies on the analytic fields, over
// independent runs, with the fitted log-log slope (the order of convergence; plain MC: 0.5).
// All estimates are at one point, so the leaf there refines as the paper's cache does.
//
//   smc-convergence [--runs R] [--max-n N] [--threshold T] [--noise A] [--csv out.csv]
// Progress on stderr; the slope table on stdout; per-N RMSE to the CSV.
#include "smc/estimator.hpp"
#include "smc/random.hpp"

#include "fields.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

using namespace smc;
using smc_test::field_kind;

namespace {

struct options {
  int runs = 16;
  long max_n = 1L << 18;
  double threshold = 32.0;
  float noise = 0.0f;  // L × (1 + noise·(2U - 1)): unit-mean noise, as a deeper estimate has
  std::string csv = "convergence.csv";
};

// Least-squares slope of -log(rmse) against log(n) for n ≥ n_min.
double fitted_order(const std::vector<long>& n, const std::vector<double>& rmse, long n_min) {
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  int k = 0;
  for (std::size_t i = 0; i < n.size(); ++i) {
    if (n[i] < n_min) continue;
    const double x = std::log(double(n[i])), y = -std::log(rmse[i]);
    sx += x, sy += y, sxx += x * x, sxy += x * y, ++k;
  }
  return (k * sxy - sx * sy) / (k * sxx - sx * sx);
}

template <typename Strategy>
std::vector<double> study(field_kind f, const options& opt, const std::vector<long>& checkpoints) {
  const isotropic_phase iso;
  const glm::vec3 wo(0, 0, 1), x(0.1f, 0.2f, 0.3f);
  const glm::dvec3 exact = smc_test::exact_integral(f, iso, wo);
  std::vector<double> mse(checkpoints.size(), 0.0);
  for (int r = 0; r < opt.runs; ++r) {
    radiance_cache_config c = radiance_cache_config::paper();
    c.threshold = opt.threshold;
    c.max_depth = 6;
    radiance_cache<glm::vec3> cache(c);
    const inscatter_estimator<Strategy> est(cache);
    immediate_recorder<> rec(cache);
    pcg32 rng(std::uint64_t(r) + 1, 77);
    glm::dvec3 sum(0.0);
    std::size_t next = 0;
    for (long i = 1; i <= opt.max_n; ++i) {
      const auto s = est.begin(x, wo, iso, {rng.next_float(), rng.next_float(), rng.next_float()});
      const float nz =
          opt.noise > 0.0f ? 1.0f + opt.noise * (2.0f * rng.next_float() - 1.0f) : 1.0f;
      sum += glm::dvec3(est.finish(s, smc_test::field(f, s.direction()) * nz, rec));
      if (next < checkpoints.size() && i == checkpoints[next]) {
        const glm::dvec3 e = sum / double(i) - exact;
        mse[next++] += glm::dot(e, e) / 3.0 / opt.runs;
      }
    }
  }
  for (double& m : mse) m = std::sqrt(m);
  return mse;
}

}  // namespace

int main(int argc, char** argv) {
  options opt;
  for (int i = 1; i < argc; i += 2) {
    // A flag without a value (--help, or a value missing) prints the usage rather than running.
    const char* value = i + 1 < argc ? argv[i + 1] : nullptr;
    const bool known =
        value && (!std::strcmp(argv[i], "--runs") || !std::strcmp(argv[i], "--max-n") ||
                  !std::strcmp(argv[i], "--threshold") || !std::strcmp(argv[i], "--noise") ||
                  !std::strcmp(argv[i], "--csv"));
    if (!known) {
      std::fprintf(stderr,
                   "usage: %s [--runs R] [--max-n N] [--threshold T] [--noise A] [--csv file]\n",
                   argv[0]);
      return 2;
    }
    if (!std::strcmp(argv[i], "--runs"))
      opt.runs = std::atoi(value);
    else if (!std::strcmp(argv[i], "--max-n"))
      opt.max_n = std::atol(value);
    else if (!std::strcmp(argv[i], "--threshold"))
      opt.threshold = std::atof(value);
    else if (!std::strcmp(argv[i], "--noise"))
      opt.noise = float(std::atof(value));
    else
      opt.csv = value;
  }
  std::vector<long> checkpoints;
  for (long n = 4; n <= opt.max_n; n *= 4) checkpoints.push_back(n);
  std::FILE* csv = std::fopen(opt.csv.c_str(), "w");
  if (!csv) {
    std::fprintf(stderr, "cannot write %s\n", opt.csv.c_str());
    return 1;
  }
  std::fprintf(csv, "field,strategy,n,rmse\n");
  std::printf(
      "| field | is0_cv0 | is0_cv1 | is0_cv2 | is1_cv0 | is1_cv1 | is1_cv2 "
      "|\n|---|---|---|---|---|---|---|\n");
  const auto start = std::chrono::steady_clock::now();
  int done = 0;
  for (field_kind f : {field_kind::smooth, field_kind::lobe, field_kind::hemisphere}) {
    std::printf("| %s |", smc_test::field_name(f));
    auto one = [&](auto strategy) {
      using S = decltype(strategy);
      const auto rmse = study<S>(f, opt, checkpoints);
      for (std::size_t i = 0; i < checkpoints.size(); ++i)
        std::fprintf(csv, "%s,%s,%ld,%.6e\n", smc_test::field_name(f), S::name(), checkpoints[i],
                     rmse[i]);
      std::printf(" %.2f |", fitted_order(checkpoints, rmse, 256));
      std::fflush(stdout);
      ++done;
      const double secs =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      std::fprintf(stderr, "\r[%2d/18] %-10s %-8s %6.1f s elapsed, ETA %5.1f s   ", done,
                   smc_test::field_name(f), S::name(), secs, secs / done * (18 - done));
    };
    one(is0_cv0{});
    one(is0_cv1{});
    one(is0_cv2{});
    one(is1_cv0{});
    one(is1_cv1{});
    one(is1_cv2{});
    std::printf("\n");
  }
  std::fprintf(stderr, "\n");
  std::fclose(csv);
  return 0;
}
