// The reference renderer's surfaces (examples/render/geometry.hpp): ray hits on quads, meshes
// and spheres; light sampling follows light_pdf_area (z-test of E[1/p] = total area, χ² of
// the light choice); bad shapes are refused without leaving a light behind.
#include "geometry.hpp"
#include "scene.hpp"

#include "statistics.hpp"

#include <smc/random.hpp>

#include <catch2/catch.hpp>
#include <glm/geometric.hpp>

#include <cmath>
#include <memory>
#include <stdexcept>
#include <vector>

using namespace render;

TEST_CASE("rays hit quads, meshes and spheres where they are", "[geometry]") {
  geometry g;
  const auto white = g.add_material({glm::vec3(0.5f), glm::vec3(0.0f)});
  g.add_quad({-1, -1, 0}, {2, 0, 0}, {0, 2, 0}, white);  // z = 0, normal +z
  g.add_sphere({0, 0, -3}, 0.5f, white);
  g.add_mesh({{-1, -1, 2}, {1, -1, 2}, {0, 1, 2}}, {{0, 1, 2}}, white);  // z = 2, normal +z
  g.commit();
  surface_hit h;
  REQUIRE(g.intersect({{0, 0, 5}, {0, 0, -1}}, 100.0f, h));
  CHECK(h.t == Approx(3.0f));  // the mesh triangle at z = 2
  CHECK(h.normal.z == Approx(1.0f));
  REQUIRE(g.intersect({{0, 0, 1}, {0, 0, -1}}, 100.0f, h));
  CHECK(h.t == Approx(1.0f));  // the quad
  REQUIRE(g.intersect({{0, 0, -1}, {0, 0, -1}}, 100.0f, h));
  CHECK(h.t == Approx(1.5f));  // the sphere's near side
  CHECK(h.normal.z == Approx(1.0f));
  CHECK_FALSE(g.intersect({{0, 0, -1}, {0, 0, -1}}, 1.4f, h));  // t_max before it
  CHECK_FALSE(g.intersect({{5, 5, 5}, {0, 0, -1}}, 100.0f, h));
  CHECK(g.unoccluded({{5, 5, 5}, {0, 0, -1}}, 100.0f));
}

TEST_CASE("thin panes are crossed, multiplying what crosses them, and opaque surfaces block",
          "[geometry]") {
  world w;  // the medium's box [-1, 1]^3
  auto g = std::make_shared<geometry>();
  material red, blue;
  red.transmittance = {0.9f, 0.2f, 0.1f};
  blue.transmittance = {0.1f, 0.3f, 0.8f};
  const auto a = g->add_material(red), b = g->add_material(blue);
  const auto opaque = g->add_material({glm::vec3(0.5f), glm::vec3(0.0f)});
  g->add_quad({-1.5f, -1, -1}, {0, 2, 0}, {0, 0, 2}, a);   // x = -1.5, before the medium
  g->add_quad({1.2f, -1, -1}, {0, 2, 0}, {0, 0, 2}, b);    // x = 1.2, after it
  g->add_quad({3, -1, -1}, {0, 2, 0}, {0, 0, 2}, opaque);  // x = 3
  g->commit();
  REQUIRE(g->pane_count() == 2);
  w.surfaces = g;
  const ray r{{-3, 0.1f, 0.2f}, {1, 0, 0}};  // the medium is t ∈ [2, 4]
  surface_hit h;
  glm::vec3 front(1.0f), back(1.0f);
  REQUIRE(w.intersect(r, h, front, back, 3.0f));
  CHECK(h.t == Approx(6.0f));
  CHECK(h.material == opaque);
  CHECK(glm::length(front - red.transmittance) <= 1e-6f);
  CHECK(glm::length(back - blue.transmittance) <= 1e-6f);
  CHECK(glm::length(w.visibility(r, 5.9f) - red.transmittance * blue.transmittance) <= 1e-6f);
  CHECK(glm::length(w.visibility(r, 1.4f) - glm::vec3(1.0f)) <= 1e-6f);  // before any pane
  CHECK(w.visibility(r, 7.0f) == glm::vec3(0.0f));                       // the opaque quad
  // from the far side: the same panes in the other order, nothing behind the origin counted
  const ray back_ray{{2.5f, 0.1f, 0.2f}, {-1, 0, 0}};  // between the blue pane and the wall
  glm::vec3 f2(1.0f), b2(1.0f);
  CHECK_FALSE(w.intersect(back_ray, h, f2, b2, 2.5f));  // escapes past the red pane
  CHECK(glm::length(f2 * b2 - red.transmittance * blue.transmittance) <= 1e-6f);
  // a pane neither reflects nor emits, and transmits at most everything
  material bad = red;
  bad.reflectance = glm::vec3(0.5f);
  CHECK_THROWS_AS(g->add_material(bad), std::invalid_argument);
  bad = red;
  bad.transmittance.x = 1.5f;
  CHECK_THROWS_AS(g->add_material(bad), std::invalid_argument);
}

TEST_CASE("light samples follow light_pdf_area", "[geometry]") {
  geometry g;
  const auto a = g.add_material({glm::vec3(0.0f), glm::vec3(2.0f)});
  const auto b = g.add_material({glm::vec3(0.0f), glm::vec3(30.0f, 20.0f, 10.0f)});
  g.add_quad({-1, 1, -1}, {2, 0, 0}, {0, 0, 2}, a);       // area 4
  g.add_sphere({0.5f, 0, 0}, 0.2f, b);                    // area 0.16π
  g.add_quad({0, -1, 0}, {0.3f, 0, 0}, {0, 0, 0.5f}, b);  // area 0.15
  g.commit();
  REQUIRE(g.light_count() == 3);
  const double areas[3] = {4.0, 0.16 * 3.14159265358979, 0.15};
  const double power[3] = {areas[0] * 2.0, areas[1] * 20.0, areas[2] * 20.0};
  const double total_power = power[0] + power[1] + power[2];
  smc::pcg32 rng(12, 1);
  const int n = 400000;
  smc_test::batch_stat inv(n);  // 1/p_area: its mean is the total area
  std::vector<double> observed(3, 0.0), expected(3, 0.0);
  int bad_pdf = 0, bad_normal = 0;
  for (int i = 0; i < n; ++i) {
    const float u0 = rng.next_float(), u1 = rng.next_float();
    const light_sample s = g.sample_light({u0, u1, rng.next_float()});
    inv.add(1.0 / double(s.pdf_area) - (areas[0] + areas[1] + areas[2]));
    // which light: its emission and the pdf it reports
    const int k = s.emission.x == 2.0f ? 0 : (std::abs(s.position.y + 1.0f) < 1e-5f ? 2 : 1);
    observed[std::size_t(k)] += 1.0;
    bad_pdf += !(std::abs(double(s.pdf_area) - power[k] / total_power / areas[k]) <=
                 1e-4 * double(s.pdf_area));
    bad_normal += !(std::abs(double(glm::length(s.normal)) - 1.0) <= 1e-5);
  }
  CHECK(bad_pdf == 0);
  CHECK(bad_normal == 0);
  for (int k = 0; k < 3; ++k) expected[std::size_t(k)] = n * power[k] / total_power;
  const auto res = smc_test::chi2_test(observed, expected);
  INFO("chi2 " << res.statistic << "; E[1/p] - area " << inv.mean() << " se "
               << inv.standard_error());
  CHECK(res.p_value >= smc_test::test_alpha);
  CHECK(std::abs(inv.mean()) <= smc_test::batch_stat::z_threshold * inv.standard_error());
}

TEST_CASE("bad shapes are refused and leave no light behind", "[geometry]") {
  geometry g;
  const auto lamp = g.add_material({glm::vec3(0.0f), glm::vec3(1.0f)});
  CHECK_THROWS_AS(g.add_quad({0, 0, 0}, {1, 0, 0}, {2, 0, 0}, lamp), std::invalid_argument);
  CHECK_THROWS_AS(g.add_quad({NAN, 0, 0}, {1, 0, 0}, {0, 1, 0}, lamp), std::invalid_argument);
  CHECK_THROWS_AS(g.add_sphere({0, 0, 0}, 1e20f, lamp), std::invalid_argument);
  CHECK_THROWS_AS(g.add_mesh({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, {{0, 1, 2}}, lamp),
                  std::invalid_argument);  // emitting meshes: NEE could not sample them
  CHECK_THROWS_AS(g.add_material({glm::vec3(1.0f), glm::vec3(0.0f)}), std::invalid_argument);
  CHECK(g.light_count() == 0);
  g.add_sphere({0, 0, 0}, 0.5f, lamp);
  g.commit();
  CHECK_THROWS_AS(g.add_quad({0, 0, 0}, {1, 0, 0}, {0, 1, 0}, lamp), std::logic_error);
  CHECK(g.light_count() == 1);
  CHECK(g.light_pdf_area(0) > 0.0f);
}
