// Statistics helpers for the tests: χ² goodness of fit (with pooling of sparse bins, as
// Mitsuba's ChiSquareTest does), the regularised incomplete gamma function behind its p-value,
// and the normal tail behind z-tests.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

namespace smc_test {

// P(a, x) = γ(a, x)/Γ(a) by its power series (converges fast for x < a + 1).
inline double gamma_p_series(double a, double x) {
  double term = 1.0 / a, sum = term;
  for (int n = 1; n < 100000; ++n) {
    term *= x / (a + n);
    sum += term;
    if (std::abs(term) < std::abs(sum) * 1e-16) break;
  }
  return sum * std::exp(-x + a * std::log(x) - std::lgamma(a));
}

// Q(a, x) = Γ(a, x)/Γ(a) by its continued fraction (modified Lentz; x ≥ a + 1).
inline double gamma_q_fraction(double a, double x) {
  const double tiny = 1e-300;
  double b = x + 1.0 - a, c = 1.0 / tiny, d = 1.0 / b, h = d;
  for (int i = 1; i < 100000; ++i) {
    const double an = -i * (i - a);
    b += 2.0;
    d = an * d + b;
    if (std::abs(d) < tiny) d = tiny;
    c = b + an / c;
    if (std::abs(c) < tiny) c = tiny;
    d = 1.0 / d;
    const double delta = d * c;
    h *= delta;
    if (std::abs(delta - 1.0) < 1e-16) break;
  }
  return std::exp(-x + a * std::log(x) - std::lgamma(a)) * h;
}

// Upper regularised incomplete gamma Q(a, x), a > 0, x ≥ 0.
inline double gamma_q(double a, double x) {
  if (!(a > 0.0) || !(x >= 0.0)) return std::numeric_limits<double>::quiet_NaN();
  if (x == 0.0) return 1.0;
  return x < a + 1.0 ? 1.0 - gamma_p_series(a, x) : gamma_q_fraction(a, x);
}

// Regularised incomplete beta I_x(a, b) by its continued fraction (modified Lentz).
inline double incomplete_beta(double a, double b, double x) {
  if (!(x >= 0.0 && x <= 1.0)) return std::numeric_limits<double>::quiet_NaN();
  if (x == 0.0 || x == 1.0) return x;
  if (x > (a + 1.0) / (a + b + 2.0)) return 1.0 - incomplete_beta(b, a, 1.0 - x);
  const double front = std::exp(std::lgamma(a + b) - std::lgamma(a) - std::lgamma(b) +
                                a * std::log(x) + b * std::log1p(-x)) /
                       a;
  const double tiny = 1e-300;
  double f = 1.0, c = 1.0, d = 0.0;
  for (int i = 0; i <= 100000; ++i) {
    const int m = i / 2;
    double num;
    if (i == 0)
      num = 1.0;
    else if (i % 2 == 0)
      num = (m * (b - m) * x) / ((a + 2.0 * m - 1.0) * (a + 2.0 * m));
    else
      num = -((a + m) * (a + b + m) * x) / ((a + 2.0 * m) * (a + 2.0 * m + 1.0));
    d = 1.0 + num * d;
    if (std::abs(d) < tiny) d = tiny;
    d = 1.0 / d;
    c = 1.0 + num / c;
    if (std::abs(c) < tiny) c = tiny;
    const double cd = c * d;
    f *= cd;
    if (std::abs(1.0 - cd) < 1e-15) break;
  }
  return front * (f - 1.0);
}

// Two-sided Student-t tail P(|T_dof| ≥ t): for means whose standard error is estimated from
// a few independent runs.
inline double student_t_two_sided(double t, double dof) {
  return incomplete_beta(0.5 * dof, 0.5, dof / (dof + t * t));
}

// P(χ²_dof ≥ x).
inline double chi2_survival(double x, double dof) { return gamma_q(0.5 * dof, 0.5 * x); }

// Two-sided normal tail P(|Z| ≥ z).
inline double normal_two_sided(double z) { return std::erfc(std::abs(z) / std::sqrt(2.0)); }

struct chi2_result {
  double statistic = 0.0;
  int dof = 0;
  double p_value = std::numeric_limits<double>::quiet_NaN();
  std::size_t pooled_bins = 0;
  // Observations in a bin of expected count 0: an outright failure.
  std::uint64_t impossible = 0;
};

// Pearson's χ² of observed counts against expected counts (same total). Bins with expected
// count below min_expected are pooled into one (Mitsuba's rule); a bin with expected 0 but
// observations makes the test fail (p = 0).
inline chi2_result chi2_test(const std::vector<double>& observed,
                             const std::vector<double>& expected, double min_expected = 5.0) {
  chi2_result res;
  std::vector<std::size_t> order(observed.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(),
            [&](std::size_t a, std::size_t b) { return expected[a] < expected[b]; });
  double pool_obs = 0.0, pool_exp = 0.0;
  int bins = 0;
  for (std::size_t idx : order) {
    const double o = observed[idx], e = expected[idx];
    if (e <= 0.0) {
      if (o > 0.0) res.impossible += std::uint64_t(o);
      continue;
    }
    if (e < min_expected) {
      pool_obs += o;
      pool_exp += e;
      ++res.pooled_bins;
      continue;
    }
    res.statistic += (o - e) * (o - e) / e;
    ++bins;
  }
  if (pool_exp > 0.0) {
    res.statistic += (pool_obs - pool_exp) * (pool_obs - pool_exp) / pool_exp;
    ++bins;
  }
  res.dof = bins - 1;
  res.p_value =
      res.impossible > 0 ? 0.0 : (res.dof > 0 ? chi2_survival(res.statistic, res.dof) : 1.0);
  return res;
}

// Mean and batch-means standard error of a stream of estimates: n values in 200 batches (the
// caller sizes n); the batch means of a learning cache's estimates are uncorrelated enough,
// and the t-test on them has 199 degrees of freedom.
struct batch_stat {
  static constexpr int batches = 200;
  // The |t| a mean must stay under: with 199 degrees of freedom P(|t| ≥ 6) ≈ 1e-8 per test,
  // under 1e-6 for a file's ~100 tests.
  static constexpr double z_threshold = 6.0;
  std::vector<double> batch;
  double sum = 0.0;
  int in_batch = 0, per_batch;
  explicit batch_stat(int n) : per_batch(n / batches) {}
  void add(double v) {
    sum += v;
    if (++in_batch == per_batch) {
      batch.push_back(sum / per_batch);
      sum = 0.0;
      in_batch = 0;
    }
  }
  double mean() const {
    double m = 0.0;
    for (double b : batch) m += b;
    return m / double(batch.size());
  }
  double standard_error() const {
    const double m = mean();
    double v = 0.0;
    for (double b : batch) v += (b - m) * (b - m);
    return std::sqrt(v / (double(batch.size()) * double(batch.size() - 1)));
  }
};

// worst = max(worst, v), except that a NaN v (or an earlier NaN) sticks, so a later
// CHECK(worst <= tol) fails on it (std::max(worst, NaN) would return worst).
template <typename T>
void keep_worst(T& worst, T v) {
  if (worst == worst && !(v <= worst)) worst = v;
}

// Significance per statistical test: with fixed seeds, a correct implementation passes a
// single test with probability 1 - 1e-8, so the whole suite (< 100 such tests) fails less
// than once in 10^6 runs.
inline constexpr double test_alpha = 1e-8;
// z threshold for a two-sided test at test_alpha: P(|Z| ≥ 5.73) ≈ 1e-8.
inline constexpr double z_threshold = 5.73;

}  // namespace smc_test
