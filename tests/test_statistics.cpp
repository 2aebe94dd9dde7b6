#include "statistics.hpp"

#include <catch2/catch.hpp>

using namespace smc_test;

TEST_CASE("gamma_q matches closed forms and tables", "[statistics]") {
  // Q(1, x) = e^-x
  for (double x : {0.1, 1.0, 2.5, 10.0, 40.0})
    CHECK(std::abs(gamma_q(1.0, x) - std::exp(-x)) <= 1e-13 * std::max(1.0, std::exp(-x)) + 1e-300);
  // Q(1/2, x) = erfc(sqrt x)
  for (double x : {0.01, 0.5, 3.0, 20.0})
    CHECK(std::abs(gamma_q(0.5, x) - std::erfc(std::sqrt(x))) <= 1e-12);
  CHECK(gamma_q(2.0, 0.0) == 1.0);
  CHECK(std::isnan(gamma_q(-1.0, 1.0)));
}

TEST_CASE("chi2 survival function matches critical values", "[statistics]") {
  struct row {
    double x, dof, p;
  };
  // Standard table values (Abramowitz & Stegun 26.8; NIST handbook 1.3.6.7.4).
  const row table[] = {{3.841459, 1, 0.05},   {6.634897, 1, 0.01},   {13.815511, 2, 0.001},
                       {18.307038, 10, 0.05}, {23.209251, 10, 0.01}, {124.342113, 100, 0.05},
                       {67.504807, 50, 0.05}, {1.610308, 5, 0.9}};
  for (const auto& r : table) {
    const double p = chi2_survival(r.x, r.dof);
    CHECK(std::abs(p - r.p) <= 1e-4 * r.p);
  }
}

TEST_CASE("chi2_test pools sparse bins and flags impossible observations", "[statistics]") {
  const std::vector<double> expected{100, 100, 100, 2, 2, 1};
  std::vector<double> observed{100, 100, 100, 2, 2, 1};
  auto res = chi2_test(observed, expected);
  CHECK(res.statistic == 0.0);
  CHECK(res.pooled_bins == 3);
  CHECK(res.dof == 3);
  CHECK(res.p_value == 1.0);

  observed = {150, 50, 100, 2, 2, 1};
  res = chi2_test(observed, expected);
  CHECK(res.p_value < 1e-6);

  res = chi2_test({10, 10, 1}, {10.5, 10.5, 0});
  CHECK(res.impossible == 1);
  CHECK(res.p_value == 0.0);
}

TEST_CASE("normal tail", "[statistics]") {
  CHECK(std::abs(normal_two_sided(1.959964) - 0.05) <= 1e-6);
  CHECK(normal_two_sided(z_threshold) <= test_alpha * 1.05);
  CHECK(normal_two_sided(z_threshold) >= test_alpha * 0.5);
}

TEST_CASE("Student-t tail matches tables", "[statistics]") {
  struct row {
    double t, dof, p;
  };
  // two-sided critical values (NIST handbook 1.3.6.7.2)
  const row table[] = {{2.228139, 10, 0.05}, {3.169273, 10, 0.01},  {2.042272, 30, 0.05},
                       {12.706205, 1, 0.05}, {1.983972, 100, 0.05}, {4.781088, 9, 0.001}};
  for (const auto& r : table) CHECK(std::abs(student_t_two_sided(r.t, r.dof) - r.p) <= 1e-3 * r.p);
  CHECK(student_t_two_sided(0.0, 5) == Approx(1.0));
  // large dof: the normal tail
  CHECK(std::abs(student_t_two_sided(3.0, 1e6) - normal_two_sided(3.0)) <= 1e-5);
  CHECK(incomplete_beta(2.0, 3.0, 0.4) == Approx(0.5248).epsilon(1e-4));
}
