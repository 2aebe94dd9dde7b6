// Next-event estimation combined with cache sampling by multiple importance sampling (the
// recipe of docs/embedding.md, "One vertex with next-event estimation"), at scattering vertices in
// a fog box lit by two spherical lights: a small, bright one above the vertices (cache sampling
// rarely hits it, NEE does) and a large, dim one just below them (NEE by area sampling is noisy so
// close to it, directional sampling is not), under a dim sky.
//
// At a vertex x the in-scattered radiance is F = ∫ f, f = L(x, ω)·Φ(ω_o, ω), Φ a
// Henyey-Greenstein phase function. The vertex's distribution (one lookup: its sample/pdf pair
// and the phase-aware control variate g = c_k·Φ(ω_o, ω_k), G = ∫ g, docs/method.md, "The vertex
// distribution") and a light sample ω_l with density p_l both estimate the same integral:
//   F̂ = G + w_c(ω_c)·(f(ω_c) - g(ω_c))/p_c(ω_c) + w_l(ω_l)·(f(ω_l) - g(ω_l))/p_l(ω_l),
// unbiased whenever w_c + w_l = 1 where p_l > 0 and w_c = 1 elsewhere. Compared here:
//   cache    w_c = 1, w_l = 0 (the lights found by cache sampling alone);
//   nee      w_l = 1 inside the lights' cones, w_c = 1 outside (NEE for lights, cache for the
//   rest); balance  w = p/(p_c + p_l) (Veach's balance heuristic); power    w = p²/(p_c² + p_l²)
//   (the power heuristic, β = 2);
// and plain Monte Carlo (phase sampling, no cache) as the unbiased reference.
// Every technique's mean must agree with plain MC (z-test), and MIS must have a lower variance
// than either technique alone. The cache learns from its own samples' L, the full radiance
// along ω_c (lights included). Exits 0 on success (run as the ctest "mis_nee_example").
#include <smc/smc.hpp>

#include <glm/geometric.hpp>

#include <cmath>
#include <cstdio>
#include <vector>

namespace {

struct sphere_light {
  glm::vec3 centre;
  float radius;
  glm::vec3 radiance;
};

struct scene {
  float sigma_t = 0.5f;  // the fog box [-1, 1]^3; the vertices are in [-0.5, 0.5]^3
  sphere_light lights[2] = {{{0.1f, 0.9f, 0.0f}, 0.03f, glm::vec3(100.0f, 90.0f, 80.0f)},
                            {{0.0f, -2.55f, 0.0f}, 2.0f, glm::vec3(20.0f, 22.0f, 25.0f)}};
  glm::vec3 sky{0.1f, 0.12f, 0.15f};

  // Distance to the first hit of a sphere (or +inf).
  static float hit(const sphere_light& s, const glm::vec3& o, const glm::vec3& d) {
    const glm::vec3 oc = o - s.centre;
    const float b = glm::dot(oc, d), c = glm::dot(oc, oc) - s.radius * s.radius;
    const float disc = b * b - c;
    if (disc < 0.0f) return INFINITY;
    const float r = std::sqrt(disc);
    const float t = -b - r > 1e-5f ? -b - r : -b + r;
    return t > 1e-5f ? t : INFINITY;
  }
  // Distance to the box's exit from inside.
  static float exit_distance(const glm::vec3& o, const glm::vec3& d) {
    float t = INFINITY;
    for (int a = 0; a < 3; ++a)
      if (d[a] != 0.0f) t = std::min(t, ((d[a] > 0.0f ? 1.0f : -1.0f) - o[a]) / d[a]);
    return t;
  }
  // The radiance arriving at x from ω, single scattering: the first light hit or the sky,
  // attenuated by the fog on the way (x in the box; the lights do not occlude each other's
  // emission beyond the first hit).
  glm::vec3 radiance(const glm::vec3& x, const glm::vec3& w) const {
    float t = exit_distance(x, w);
    glm::vec3 L = sky;
    for (const auto& l : lights) {
      const float th = hit(l, x, w);
      if (th < t) {
        t = th;
        L = l.radiance;
      }
    }
    return L * std::exp(-sigma_t * t);
  }
  // NEE: light i chosen with probability ½, a point uniform on its surface (area sampling);
  // returns the direction and its solid-angle density over both lights (0 if none hit there).
  float light_pdf(const glm::vec3& x, const glm::vec3& w) const {
    float p = 0.0f;
    for (const auto& l : lights) {
      const float t = hit(l, x, w);
      if (!(t < INFINITY)) continue;
      // uniform area sampling of the whole sphere: the visible point's density, ×2 for the far
      // side's point on the same line (both map to ω; the far one is occluded, L there is the
      // near one's: still counted, since ω is what is sampled)
      const glm::vec3 y = x + t * w, n = glm::normalize(y - l.centre);
      const float cos_l = std::max(std::abs(glm::dot(n, w)), 1e-6f);
      const float pa = 1.0f / (4.0f * smc::pi * l.radius * l.radius);
      float pw = pa * t * t / cos_l;
      // the far intersection on the same line
      const glm::vec3 oc = x - l.centre;
      const float b = glm::dot(oc, w), c = glm::dot(oc, oc) - l.radius * l.radius;
      const float t2 = -b + std::sqrt(std::max(0.0f, b * b - c));
      if (t2 > t + 1e-6f) {
        const glm::vec3 n2 = glm::normalize(x + t2 * w - l.centre);
        pw += pa * t2 * t2 / std::max(std::abs(glm::dot(n2, w)), 1e-6f);
      }
      p += 0.5f * pw;
    }
    return p;
  }
  glm::vec3 sample_light(const glm::vec3& x, float u0, float u1, float u2) const {
    const sphere_light& l = lights[u0 < 0.5f ? 0 : 1];
    const glm::vec3 y = l.centre + l.radius * smc::sample_uniform_sphere({u1, u2});
    return glm::normalize(y - x);
  }
};

struct tally {
  std::vector<double> batch;
  double sum = 0.0, sum2 = 0.0, in = 0.0;
  int n = 0, per;
  explicit tally(int per_batch) : per(per_batch) {}
  void add(double v) {
    sum += v;
    sum2 += v * v;
    in += v;
    if (++n % per == 0) {
      batch.push_back(in / per);
      in = 0.0;
    }
  }
  double mean() const { return sum / n; }
  double variance() const { return sum2 / n - mean() * mean(); }
  double standard_error() const {
    double m = 0.0, v = 0.0;
    for (double b : batch) m += b / double(batch.size());
    for (double b : batch) v += (b - m) * (b - m);
    return std::sqrt(v / (double(batch.size()) * double(batch.size() - 1)));
  }
};

}  // namespace

int main() {
  const scene sc;
  smc::radiance_cache_config config;  // bounds [-1, 1]^3
  config.threshold = 64.0;
  config.max_depth = 4;
  smc::radiance_cache<glm::vec3> cache(config);
  // defensive ε = 0.1; phase-aware: the product form of the vertex distribution
  const smc::inscatter_estimator<smc::is1_cv2> est(cache, smc::default_defensive, true);
  smc::immediate_recorder<> rec(cache);
  const smc::henyey_greenstein phase(0.4f);
  const glm::vec3 wo(0.0f, 0.0f, 1.0f);  // toward the previous vertex, the same at every x
  smc::pcg32 rng(42, 7);
  auto channel_sum = [](const glm::vec3& v) { return double(v.x) + double(v.y) + double(v.z); };

  // learn first (the cache's own samples), then measure every technique at the same vertices
  const int warmup = 1000000, n = 400000;
  auto vertex = [&] {
    return glm::vec3(rng.next_float(), rng.next_float(), rng.next_float()) - 0.5f;
  };
  for (int i = 0; i < warmup; ++i) {
    const glm::vec3 x = vertex();
    const auto s = est.begin(x, wo, phase, {rng.next_float(), rng.next_float(), rng.next_float()});
    est.finish(s, sc.radiance(x, s.direction()), rec);
  }
  const char* names[] = {"plain MC", "cache", "nee", "balance", "power"};
  std::vector<tally> t(5, tally(n / 200));
  for (int i = 0; i < n; ++i) {
    const glm::vec3 x = vertex();
    // plain MC: phase sampling alone
    {
      const auto ps = phase.sample(wo, {rng.next_float(), rng.next_float()});
      t[0].add(channel_sum(sc.radiance(x, ps.direction) * (phase.eval(wo, ps.direction) / ps.pdf)));
    }
    // one lookup; a cache sample ω_c and a light sample ω_l
    smc::lobe_table table;  // the caller's scratch: Φ(ω_o, ω_k) at the leaf's cell centres
    const auto d = est.distribution(x, wo, phase, table);
    const auto s = est.begin(x, d, {rng.next_float(), rng.next_float(), rng.next_float()});
    const glm::vec3 Lc = sc.radiance(x, s.direction());
    const glm::vec3 wl = sc.sample_light(x, rng.next_float(), rng.next_float(), rng.next_float());
    const glm::vec3 Ll = sc.radiance(x, wl);
    const float pc_c = s.pdf, pl_c = sc.light_pdf(x, s.direction());  // densities at ω_c
    const float pc_l = d.pdf(wl), pl_l = sc.light_pdf(x, wl);         // and at ω_l
    // the residuals (f - g)/p of each sample under its own technique
    const glm::vec3 rc = (Lc * s.factor - s.g) / pc_c;
    // (a light direction that rounding made miss its light has density 0: no contribution)
    const glm::vec3 rl = pl_l > 0.0f ? (Ll * d.factor(wl) - d.control(wl)) / pl_l : glm::vec3(0.0f);
    const glm::vec3 G = d.integral();
    t[1].add(channel_sum(G + rc));
    t[2].add(channel_sum(G + (pl_c > 0.0f ? glm::vec3(0.0f) : rc) + rl));
    const float wb_l = pl_l > 0.0f ? pl_l / (pc_l + pl_l) : 0.0f;
    const float wp_l = pl_l > 0.0f ? pl_l * pl_l / (pc_l * pc_l + pl_l * pl_l) : 0.0f;
    t[3].add(channel_sum(G + rc * (pc_c / (pc_c + pl_c)) + rl * wb_l));
    t[4].add(channel_sum(G + rc * (pc_c * pc_c / (pc_c * pc_c + pl_c * pl_c)) + rl * wp_l));
    est.record(s, Lc, rec);  // the cache keeps learning from its own samples
  }

  std::printf("%-9s %12s %12s %14s %8s\n", "technique", "mean", "std. error", "var./sample", "z");
  bool ok = true;
  for (int k = 0; k < 5; ++k) {
    const double se = std::sqrt(t[k].standard_error() * t[k].standard_error() +
                                t[0].standard_error() * t[0].standard_error());
    const double z = k == 0 ? 0.0 : (t[k].mean() - t[0].mean()) / se;
    std::printf("%-9s %12.6f %12.6f %14.6f %8.2f\n", names[k], t[k].mean(), t[k].standard_error(),
                t[k].variance(), z);
    ok = ok && std::abs(z) <= 6.0;  // unbiased against plain MC: P(|t| ≥ 6) ≈ 1e-8
  }
  const double single = std::min(t[1].variance(), t[2].variance());
  const bool lower = t[3].variance() < single && t[4].variance() < single;
  std::printf(
      "MIS variance below both single techniques: %s (balance %.3f, power %.3f of the "
      "better single one)\n",
      lower ? "yes" : "no", t[3].variance() / single, t[4].variance() / single);
  std::printf("%s\n", ok && lower ? "PASS" : "FAIL");
  return ok && lower ? 0 : 1;
}
