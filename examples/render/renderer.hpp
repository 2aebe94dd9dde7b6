// A progressive render of a scene (scene.hpp): passes of one sample per pixel, over tiles on a
// persistent thread pool, into per-pixel sums; the cache (if the strategy uses one) learns
// online:
//   staged (default): each thread buffers its records; after every stage_spp passes they are
//     merged in key order (smc::merge_stage). Any thread count gives the same image.
//   immediate: the paper's exact online updates, one thread.
// With a time budget, a pilot first measures the cache's efficiency against plain MC and the
// same estimator without the cache and keeps the best; then a tuning window races the
// automatic camera split, deep estimator and splitting against the other values in trial
// passes. Neither's passes are in the image (docs/method.md, "The pilot", "The tuning window").
// Shared by smc-render, the Figure 3 study and the integrator tests.
#pragma once

#include "image.hpp"
#include "integrator.hpp"
#include "scene.hpp"
#include "thread_pool.hpp"

#include <smc/estimator.hpp>
#include <smc/random.hpp>
#include <smc/serialize.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <fstream>
#include <functional>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace render {

// The mean of pass means (render_session::pass_means) and its standard error from their
// spread: they are uncorrelated, so var(mean) = Σ(m_i - mean)² / (n(n - 1)).
struct mean_estimate {
  double mean = 0.0, se = 0.0;
};
inline mean_estimate mean_of_passes(const std::vector<double>& m) {
  mean_estimate r;
  const double n = double(m.size());
  for (double v : m) r.mean += v / n;
  double var = 0.0;
  for (double v : m) var += (v - r.mean) * (v - r.mean);
  r.se = n > 1.0 ? std::sqrt(var / (n * (n - 1.0))) : 0.0;
  return r;
}

enum class learning_mode { staged, immediate };

struct render_options {
  int width = 64, height = 64;
  learning_mode learning = learning_mode::staged;
  int stage_spp = 1;  // passes per stage (staged learning)
  std::string strategy = "is1_cv2";
  integrator_settings integrator;
  // the integrator settings as asked, before the automatic choices were made in `integrator`
  // (settings.hpp, resolve); unset: `integrator` is as asked. The pilot measures the choices
  // left automatic both ways (render_session::retuned_candidates).
  std::optional<integrator_settings> asked;
  // the library's defaults (spatial depth 4, directional resolution capped at 16 × 8, T = 128:
  // the fastest at equal time, docs/results.md "Equal time"); bounds: the medium's box
  smc::radiance_cache_config cache;
  std::uint64_t seed = 1;
  int threads = 1;
  int tile = 8;
  // A render with a time budget (render_session::set_time_budget) and a cache starts with a
  // pilot against plain MC (free flight) and the same estimator without the cache, and keeps
  // the most efficient (docs/method.md, "The pilot"); this share of the budget, 0: none.
  double pilot = 0.03;
  // ... and, if the pilot keeps the cache, a tuning window that races the cache as configured
  // against the other values of the global choices left automatic (render_session::
  // retuned_candidates; docs/method.md, "The tuning window")
  bool tuning = true;
};

// splitmix64: decorrelates (seed, pass) into a generator position.
inline std::uint64_t mix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

class render_session {
  using trace_fn = std::function<glm::vec3(const ray&, smc::pcg32&, path_stats&, int, std::uint64_t,
                                           const pixel_guide&)>;

 public:
  render_session(const render_session&) = delete;  // trace_ captures this
  render_session& operator=(const render_session&) = delete;
  render_session(const world& scene, const render_options& opt)
      : scene_(scene),
        opt_(opt),
        camera_(scene.camera, opt.width, opt.height),
        sums_(std::size_t(opt.width) * std::size_t(opt.height), glm::dvec3(0.0)),
        squares_(sums_.size(), glm::dvec3(0.0)),
        variance_(sums_.size(), 0.0f),
        pool_(std::make_unique<thread_pool>(opt.threads)) {
    if (opt.width <= 0 || opt.height <= 0)
      throw std::invalid_argument("image size must be positive");
    if (opt.threads < 1) throw std::invalid_argument("--threads must be >= 1");
    if (opt.stage_spp < 1) throw std::invalid_argument("--stage-spp must be >= 1");
    if (opt.learning == learning_mode::immediate && opt.threads > 1)
      throw std::invalid_argument(
          "immediate learning is single-threaded; use staged learning for --threads > 1");
    staged_.resize(std::size_t(opt.threads));
    smc::radiance_cache_config cfg = opt.cache;
    cfg.bounds = scene.box;
    cache_ = std::make_unique<smc::radiance_cache<glm::vec3>>(cfg);
    const bool known = smc::dispatch_strategy(opt.strategy.c_str(), [&](auto strategy) {
      using S = decltype(strategy);
      uses_cache_ = S::uses_cache;
      make_trace_ = [this](const integrator_settings& set, bool record, integrator_settings* used) {
        return traced<S>(set, record, used);
      };
      trace_ = make_trace_(opt_.integrator, true, &resolved_);
    });
    if (!known) throw std::invalid_argument("unknown strategy '" + opt.strategy + "'");
    // the harmonic control variate reads the leaves' projections (smc::radiance_cache_config)
    cache_->set_harmonics(uses_cache_ && resolved_.phase_aware.value_or(false) &&
                          resolved_.phase_method == smc::phase_method::harmonic);
  }

  // One pass: one sample per pixel, pixels in tiles over the threads, into the image (or,
  // during the pilot, into the pilot's tallies).
  void run_pass() {
    if (piloting_) return pilot_pass();
    double mean = 0.0;
    seconds_ += learning_pass(trace_, sums_, squares_, &stats_, true, 1, &mean);
    pass_means_.push_back(mean);
    ++spp_;
    if (!tuning_.empty() && seconds_ >= tune_from_) trial_pass();
  }

  // Starts the pilot (render_options::pilot) and the tuning window (render_options::tuning)
  // for a render of this many seconds: a strategy with a cache only, before the first pass.
  void set_time_budget(double seconds) {
    if (!uses_cache_ || next_pass_ > 0 || budgeted_ || !(seconds > 0.0)) return;
    budgeted_ = true;
    if (opt_.pilot > 0.0) start_pilot(opt_.pilot * seconds);
    // the tuning window, if the cache is kept: the cache as configured against itself with each
    // global choice the settings leave to the rules made the other way
    auto candidates = opt_.tuning ? retuned_candidates() : std::vector<candidate>();
    if (candidates.empty()) return;
    candidates.insert(candidates.begin(),
                      candidate{opt_.asked ? *opt_.asked : opt_.integrator, "as configured"});
    for (const candidate& c : candidates) {
      integrator_settings used;
      trace_fn t = make_trace_(c.settings, true, &used);
      tuning_.push_back({std::move(t), pilot_tally(sums_.size()), used, c.label});
    }
    tune_from_ = kTuning[0] * seconds;
    trial_budget_ = kTuning[1] * seconds;
  }
  // The pilot's outcome: none run yet (or none asked), the cache kept, plain MC (free flight) or
  // the render's estimator without the cache chosen.
  enum class pilot_result { none, cache, plain, uncached };
  pilot_result pilot() const { return pilot_result_; }
  // The efficiency (1 / (variance × seconds) per pass) of the cache as configured over the
  // best rival's without a cache in the pilot.
  double pilot_ratio() const { return pilot_ratio_; }
  double pilot_seconds() const { return pilot_spent_; }
  // Each candidate's efficiency over its last judged window and its passes there, the cache as
  // configured first: what the pilot's choice was made from, and the tuning window's.
  struct pilot_entry {
    std::string label;
    double efficiency;
    int passes;
  };
  const std::vector<pilot_entry>& pilot_report() const { return pilot_report_; }
  const std::vector<pilot_entry>& tuning_report() const { return tuning_report_; }
  // Whether the tuning window replaced the settings as configured (integrator_used: the new).
  bool retuned() const { return retuned_; }

  // The candidates of the tuning window (docs/method.md, "The tuning window"): for each global
  // choice of the ray-cv estimator with the residual roulette that the settings leave unset,
  // the other value from the one its rule gives — the camera split (2 or 5) and the estimator
  // below the camera segment (ray-cv or free flight with the cache on the camera segment only)
  // — and, with ray-cv below, the efficiency splitting (s from the leaves' residual moments and
  // the measured costs, roulette only below the camera segment) for the residual roulette.
  struct candidate {
    integrator_settings settings;  // as asked, one choice made
    std::string label;
  };
  std::vector<candidate> retuned_candidates() const {
    std::vector<candidate> out;
    const integrator_settings& asked = opt_.asked ? *opt_.asked : opt_.integrator;
    if (!uses_cache_ || resolved_.kind != estimator_kind::ray_cv ||
        *resolved_.splitting != splitting_kind::roulette)
      return out;
    if (!asked.camera_split) {
      integrator_settings s = asked;
      s.camera_split = *resolved_.camera_split == kSplits[0] ? kSplits[1] : kSplits[0];
      out.push_back({s, "camera split " + std::to_string(int(*s.camera_split))});
    }
    if (!asked.deep && !asked.cache_bounces) {
      integrator_settings s = asked;
      s.deep = *resolved_.deep == estimator_kind::ray_cv ? estimator_kind::free_flight
                                                         : estimator_kind::ray_cv;
      out.push_back({s, std::string(estimator_name(*s.deep)) + " below"});
    }
    if (!asked.splitting && *resolved_.deep == estimator_kind::ray_cv) {
      integrator_settings s = asked;
      s.splitting = splitting_kind::efficiency;
      out.push_back({s, "efficiency splitting"});
    }
    return out;
  }

  // The stage boundary: merge the threads' records into the cache (also call it before
  // saving or inspecting a cache mid-stage).
  void end_stage() {
    std::size_t records = 0;
    for (const auto& b : staged_) records += b.records().size();
    peak_stage_records_ = std::max(peak_stage_records_, records);
    if (uses_cache_) {
      smc::merge_stage(*cache_, staged_, unsigned(opt_.threads), *pool_);
      for (auto& b : staged_) b.reserve(records);  // the next stage buffers without allocating
    }
  }
  // Most records buffered in one stage, and the bytes one takes.
  std::size_t peak_stage_records() const { return peak_stage_records_; }
  static constexpr std::size_t bytes_per_record() { return sizeof(smc::staged_record<glm::vec3>); }

  // Warm start: replaces the (still empty) cache by one saved earlier for the same scene.
  void load_cache(const std::string& path, std::size_t memory_limit = std::size_t(4) << 30) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw std::runtime_error("cannot read " + path);
    auto loaded = smc::load<glm::vec3>(in, memory_limit);
    const auto& b = loaded.config().bounds;
    if (b.lower != scene_.box.lower || b.upper != scene_.box.upper)
      throw std::runtime_error(path + ": the cache's bounds differ from the scene's medium");
    const bool harmonics = cache_->config().harmonics;  // derived state: not in the file
    *cache_ = std::move(loaded);
    cache_->set_harmonics(harmonics);
    cache_->set_policy(opt_.cache.policy);  // this render's settings, not the file's
  }
  void save_cache(const std::string& path) {
    end_stage();
    std::ofstream out(path, std::ios::binary);
    if (!out) throw std::runtime_error("cannot write " + path);
    smc::save(*cache_, out);
  }

  int spp() const { return spp_; }
  double seconds() const { return seconds_; }
  const path_stats& stats() const { return stats_; }
  // Mean over pixels and channels of each pass's samples. Every estimate is unbiased given
  // the cache state before it, so these are martingale differences around the true image
  // mean: uncorrelated, which lets a test estimate the variance of their average.
  const std::vector<double>& pass_means() const { return pass_means_; }
  bool uses_cache() const { return uses_cache_; }
  // The integrator's settings as it resolved them (render_options::integrator's automatic
  // choices made).
  const integrator_settings& integrator_used() const { return resolved_; }
  const smc::radiance_cache<glm::vec3>& cache() const { return *cache_; }

  // Per-pixel standard error of the mean, from the sample variance: meaningful when a pixel's
  // samples are independent (plain MC), not for a learning cache.
  image standard_error() const {
    image img(opt_.width, opt_.height);
    const double n = double(spp_);
    for (std::size_t i = 0; i < sums_.size(); ++i) {
      const glm::dvec3 m = sums_[i] / n;
      const glm::dvec3 var =
          glm::max(squares_[i] / n - m * m, glm::dvec3(0.0)) * (n / std::max(n - 1.0, 1.0));
      img.pixels[i] = glm::vec3(glm::sqrt(var / n));
    }
    return img;
  }

  image mean() const {
    image img(opt_.width, opt_.height);
    for (std::size_t i = 0; i < sums_.size(); ++i)
      img.pixels[i] = glm::vec3(sums_[i] / double(spp_ > 0 ? spp_ : 1));
    return img;
  }

 private:
  // A pilot candidate's passes: per-pixel sums over the passes it is judged on, their count and
  // time.
  struct pilot_tally {
    std::vector<glm::dvec3> sums, squares;
    int passes = 0;
    double seconds = 0.0;
    pilot_tally() = default;
    explicit pilot_tally(std::size_t pixels)
        : sums(pixels, glm::dvec3(0.0)), squares(pixels, glm::dvec3(0.0)) {}
    // 1 / (mean per-pixel variance of one pass × seconds per pass), the mean over the pixels
    // that saw light (a trial pass traces a subset); 0 without two passes
    double efficiency() const {
      if (passes < 2 || !(seconds > 0.0)) return 0.0;
      const double n = double(passes);
      double var = 0.0;
      std::size_t lit = 0;
      for (std::size_t i = 0; i < sums.size(); ++i) {
        if (squares[i] == glm::dvec3(0.0)) continue;
        const glm::dvec3 m = sums[i] / n;
        const glm::dvec3 v = (squares[i] / n - m * m) * (n / (n - 1.0));
        var += (v.x + v.y + v.z) / 3.0;
        ++lit;
      }
      if (lit > 0) var /= double(lit);
      return var > 0.0 ? 1.0 / (var * seconds / n) : std::numeric_limits<double>::infinity();
    }
  };

  // A trace of strategy S with these settings (resolved into *used): recording into the cache
  // (the staged recorders, or at once) or only reading it (a pilot rival).
  template <typename S>
  trace_fn traced(const integrator_settings& set, bool record, integrator_settings* used) {
    auto integ = std::make_shared<integrator<S>>(scene_, *cache_, set);
    if (used) *used = integ->settings();
    if (!record)
      return [integ](const ray& r, smc::pcg32& rng, path_stats& st, int, std::uint64_t,
                     const pixel_guide& guide) {
        smc::null_recorder rec;
        return integ->radiance(r, rng, rec, st, guide);
      };
    return [this, integ](const ray& r, smc::pcg32& rng, path_stats& st, int thread,
                         std::uint64_t key, const pixel_guide& guide) {
      if (opt_.learning == learning_mode::immediate) {
        smc::immediate_recorder<> rec(*cache_);
        return integ->radiance(r, rng, rec, st, guide);
      }
      auto& rec = staged_[std::size_t(thread)];
      rec.begin_path(key);
      return integ->radiance(r, rng, rec, st, guide);
    };
  }

  // One pass of `trace` with pass index `pass` (its random numbers and record keys) into sums
  // and squares, of the pixels (x + 2y) % stride = 0; its path statistics into *into; the
  // per-pixel recent variance (the efficiency splitting's) with `guide_variance`. Returns the
  // pass's mean over pixels and channels.
  double trace_pass(const trace_fn& trace, std::uint64_t pass, std::vector<glm::dvec3>& sums,
                    std::vector<glm::dvec3>& squares, path_stats* into, bool guide_variance,
                    int stride = 1) {
    const int tiles_x = (opt_.width + opt_.tile - 1) / opt_.tile;
    const int tiles = tiles_x * ((opt_.height + opt_.tile - 1) / opt_.tile);
    std::atomic<int> next{0};
    const std::uint64_t pass_seed = mix64(opt_.seed * 0x100000001b3ULL + pass);
    std::vector<path_stats> stats(std::size_t(opt_.threads));
    std::vector<double> pass_sum(std::size_t(opt_.threads), 0.0);
    // the efficiency policy's costs, in segments + vertices, from the passes so far
    pixel_guide guide;
    if (stats_.paths > 0 && stats_.vertices > 0) {
      const double work = double(stats_.segments + stats_.vertices);
      guide.cost = float(work / double(stats_.paths));
      guide.continuation_cost = float((work - double(stats_.paths)) / double(stats_.vertices));
    }
    // (read by the efficiency splitting only, of the settings or of a tuning candidate; a
    // trial pass reads the image's variance and does not update it)
    const bool guided = spp_ >= 8;
    const double n = double(spp_ + 1);  // the image's samples after this pass
    const std::function<void(int)> work = [&](int thread) {
      // Per-path counters live on this thread's stack and are written back once: adjacent
      // per-thread slots updated per path would share a cache line (false sharing).
      path_stats local;
      double local_sum = 0.0;
      for (int t; (t = next.fetch_add(1)) < tiles;) {
        const int x0 = (t % tiles_x) * opt_.tile, y0 = (t / tiles_x) * opt_.tile;
        for (int y = y0; y < std::min(y0 + opt_.tile, opt_.height); ++y)
          for (int x = x0; x < std::min(x0 + opt_.tile, opt_.width); ++x) {
            if ((x + 2 * y) % stride != 0) continue;  // a trial pass's subset
            const std::size_t pixel = std::size_t(y) * std::size_t(opt_.width) + std::size_t(x);
            smc::pcg32 rng(pass_seed, pixel);  // per pixel and sample: reproducible
            const ray r = camera_.generate(x, y, rng.next_float(), rng.next_float());
            // keys in tile order, so each thread records in increasing key order (the merge's
            // runs, recorder.hpp); unique per path and independent of the threads
            const std::uint64_t key = (pass * std::uint64_t(tiles) + std::uint64_t(t)) *
                                          std::uint64_t(opt_.tile) * std::uint64_t(opt_.tile) +
                                      std::uint64_t((y - y0) * opt_.tile + (x - x0));
            pixel_guide g = guide;
            g.variance = guided ? variance_[pixel] : 0.0f;
            const glm::dvec3 L(trace(r, rng, local, thread, key, g));
            sums[pixel] += L;
            squares[pixel] += L * L;
            if (guide_variance) {
              // the sample variance of recent samples (an exponential window of 64 passes)
              const double mean = (sums[pixel].x + sums[pixel].y + sums[pixel].z) / (3.0 * n);
              const double dev = (L.x + L.y + L.z) / 3.0 - mean;
              const double w = 1.0 / std::min(n, 64.0);
              variance_[pixel] = float((1.0 - w) * double(variance_[pixel]) + w * dev * dev);
            }
            local_sum += L.x + L.y + L.z;
          }
      }
      stats[std::size_t(thread)] = local;
      pass_sum[std::size_t(thread)] = local_sum;
    };
    pool_->run(work);
    if (into)
      for (const auto& st : stats) into->merge(st);
    double total = 0.0;
    for (double v : pass_sum) total += v;
    return total / (3.0 * double(sums.size()));
  }

  // A pass of the render's own sequence (next_pass_: its random numbers and record keys) that
  // records into the cache, with the stage boundary after it: its seconds (and its mean).
  double learning_pass(const trace_fn& trace, std::vector<glm::dvec3>& sums,
                       std::vector<glm::dvec3>& squares, path_stats* into, bool guide_variance,
                       int stride, double* mean = nullptr) {
    const auto start = std::chrono::steady_clock::now();
    const double m = trace_pass(trace, next_pass_++, sums, squares, into, guide_variance, stride);
    if (opt_.learning == learning_mode::staged && next_pass_ % opt_.stage_spp == 0) end_stage();
    if (mean) *mean = m;
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }

  // The pilot against the renders without the cache, for this many seconds.
  void start_pilot(double seconds) {
    pilot_seconds_ = seconds;
    piloting_ = true;
    auto uncached = [&](const integrator_settings& set, pilot_result kind, double margin,
                        const char* label) {
      rivals_.push_back({traced<smc::is0_cv0>(set, false, nullptr), pilot_tally(sums_.size()), kind,
                         margin, label});
    };
    integrator_settings plain;
    plain.kind = estimator_kind::free_flight;
    plain.roulette_depth = opt_.integrator.roulette_depth;
    plain.max_bounces = opt_.integrator.max_bounces;
    // plain MC wins if it is more efficient; the render's own estimator without the cache, the
    // same render but for the cache, must be kUncachedMargin times as efficient: the pilot
    // sees a young cache, which gains as it learns (docs/results.md, "Safe by default")
    uncached(plain, pilot_result::plain, 1.0, "plain MC");
    if (resolved_.kind != estimator_kind::free_flight)
      uncached(resolved_, pilot_result::uncached, kUncachedMargin, "without the cache");
    pilot_cache_ = pilot_tally(sums_.size());
    judge_from_ = 0.5 * pilot_seconds_;
    judge_until_ = pilot_seconds_;
  }

  // One pilot step: a pass of the cache (learning; judged over the pilot's second half), then
  // passes of each rival until each has had a third of the cache's judged time. At the pilot's
  // end the most efficient goes on, and the image starts empty: no pilot pass is in it, so the
  // choice cannot bias it.
  void pilot_pass() {
    const auto start = std::chrono::steady_clock::now();
    const bool judged = pilot_spent_ >= judge_from_;
    if (scratch_.sums.empty()) scratch_ = pilot_tally(sums_.size());
    pilot_tally& c = judged ? pilot_cache_ : scratch_;
    const double cache_time = learning_pass(trace_, c.sums, c.squares, &stats_, false, 1);
    if (judged) {
      ++c.passes;
      c.seconds += cache_time;
      judged_seconds_ += cache_time;
    }
    path_stats ignored;
    for (std::size_t k = 0; k < rivals_.size(); ++k) {
      rival& r = rivals_[k];
      while (r.spent < judged_seconds_ / 3.0 || (judged && r.tally.passes < 2)) {
        const auto t0 = std::chrono::steady_clock::now();
        // each rival's own random numbers (bits 59-62), apart from the cache's passes
        trace_pass(r.trace, rival_pass_++ | (std::uint64_t(k + 1) << 59), r.tally.sums,
                   r.tally.squares, &ignored, false);
        const double t =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        ++r.tally.passes;
        r.tally.seconds += t;
        r.spent += t;
      }
    }
    pilot_spent_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    seconds_ = pilot_spent_;
    // it ends at its share of the budget once every candidate has two judged passes, or at
    // three times its share whatever they have (a tiny budget: then the cache is kept unless
    // a rival measured better)
    const bool overdue = pilot_spent_ >= 3.0 * pilot_seconds_;
    if (!overdue && (pilot_spent_ < judge_until_ || pilot_cache_.passes < 2)) return;
    const double ec = pilot_cache_.efficiency();
    double best = 0.0, best_margin = 0.0;
    const rival* winner = nullptr;
    for (const rival& r : rivals_) {
      const double e = r.tally.efficiency();
      best = std::max(best, e);
      if (e > ec * r.margin && e / r.margin > best_margin) {
        best_margin = e / r.margin;
        winner = &r;
      }
    }
    pilot_ratio_ = best > 0.0 ? ec / best : std::numeric_limits<double>::infinity();
    // a young cache that loses is judged again, on a new window of half the share (the rivals,
    // which do not learn, go on with their tallies): the cache gains as it learns
    if (winner && !overdue && next_pass_ < kMaturePasses) {
      judge_from_ = pilot_spent_;
      judge_until_ = pilot_spent_ + 0.5 * pilot_seconds_;
      pilot_cache_ = pilot_tally(sums_.size());
      return;
    }
    piloting_ = false;
    pilot_report_ = {{"cache", ec, pilot_cache_.passes}};
    for (const rival& r : rivals_)
      pilot_report_.push_back({r.label, r.tally.efficiency(), r.tally.passes});
    if (winner) {  // no more records
      pilot_result_ = winner->kind;
      trace_ = winner->trace;
      uses_cache_ = false;
      tuning_.clear();
      for (auto& b : staged_) b.clear();
    } else {
      pilot_result_ = pilot_result::cache;
    }
    rivals_.clear();
    pilot_cache_ = scratch_ = pilot_tally();
    stats_ = path_stats();  // the image's passes' alone from here
  }

  // One trial pass of the tuning window (docs/method.md, "The tuning window"): the candidate
  // still racing that has had the least time, on every kTrialStride-th pixel, recording like an
  // image pass (so that its cost counts the records and the merge), into its tally, not the
  // image. Once every candidate racing
  // has kRacePasses passes, those below kRaceDrop times the best's efficiency leave the race
  // (all but the cache as configured, which the others are measured against).
  // When the trials have had their share of the budget (or one is left) the most efficient
  // goes on if it beats the cache as configured by kRetunedMargin (or that one left the race).
  // No trial pass is in the image, so the choice cannot bias it.
  void trial_pass() {
    tuning_entry* t = nullptr;
    for (auto& e : tuning_)
      if (e.racing && (!t || e.tally.seconds < t->tally.seconds)) t = &e;
    path_stats ignored;
    const double dt =
        learning_pass(t->trace, t->tally.sums, t->tally.squares, &ignored, false, kTrialStride);
    ++t->tally.passes;
    t->tally.seconds += dt;
    trial_spent_ += dt;
    seconds_ += dt;
    for (const auto& e : tuning_)
      if (e.racing && e.tally.passes < kRacePasses) return;
    std::vector<double> eff(tuning_.size());  // each candidate's, once (an O(pixels) sum)
    double best = 0.0;
    for (std::size_t j = 0; j < tuning_.size(); ++j) {
      eff[j] = tuning_[j].tally.efficiency();
      if (tuning_[j].racing) best = std::max(best, eff[j]);
    }
    int racing = 0;
    for (std::size_t j = 0; j < tuning_.size(); ++j) {
      // the configured stays: the others are measured against it
      if (j > 0 && tuning_[j].racing && !(eff[j] >= kRaceDrop * best)) tuning_[j].racing = false;
      racing += tuning_[j].racing ? 1 : 0;
    }
    if (racing > 1 && trial_spent_ < trial_budget_) return;
    auto score = [&](std::size_t j) { return tuning_[j].racing ? eff[j] : -1.0; };
    std::size_t winner = 0;
    for (std::size_t j = 1; j < tuning_.size(); ++j)
      if (score(j) > score(winner) * (winner == 0 ? kRetunedMargin : 1.0)) winner = j;
    for (std::size_t j = 0; j < tuning_.size(); ++j)
      tuning_report_.push_back({tuning_[j].label, eff[j], tuning_[j].tally.passes});
    if (winner > 0) {
      trace_ = tuning_[winner].trace;
      resolved_ = tuning_[winner].settings;
      retuned_ = true;
    }
    tuning_.clear();
  }

  // A pilot rival: a render without the cache, and how much more efficient than the cache it
  // must be to be chosen.
  struct rival {
    trace_fn trace;
    pilot_tally tally;
    pilot_result kind;
    double margin;
    std::string label;
    double spent = 0.0;  // its seconds over the whole pilot (the tally's: its window's)
  };
  // A candidate of the tuning window: the cache with these settings, recording.
  struct tuning_entry {
    trace_fn trace;
    pilot_tally tally;
    integrator_settings settings;
    std::string label;
    bool racing = true;
  };
  static constexpr double kUncachedMargin = 1.5;
  // a retuned cache reads the same cache: a margin against the noise of a few passes only
  static constexpr double kRetunedMargin = 1.1;
  // the tuning window: from this share of the budget (late enough for a cache that has
  // learned, early enough for the choice to pay), for this share of it in trials
  static constexpr double kTuning[2] = {0.1, 0.02};
  static constexpr int kTrialStride = 4;  // a trial pass traces every 4th pixel
  static constexpr int kRacePasses = 8;
  static constexpr double kRaceDrop = 0.4;
  static constexpr float kSplits[2] = {2.0f, 5.0f};  // the camera splits the pilot compares
  // cache passes (stages at stage_spp 1) before a loss of the cache to a render without it is
  // accepted before the cap
  static constexpr std::uint64_t kMaturePasses = 64;

  const world& scene_;
  render_options opt_;
  camera camera_;
  std::unique_ptr<smc::radiance_cache<glm::vec3>> cache_;
  std::vector<smc::staged_recorder<glm::vec3>> staged_;
  std::size_t peak_stage_records_ = 0;
  trace_fn trace_;
  // a trace of the session's strategy with other settings (resolved into the last argument)
  std::function<trace_fn(const integrator_settings&, bool, integrator_settings*)> make_trace_;
  std::vector<rival> rivals_;  // the pilot's
  std::vector<glm::dvec3> sums_, squares_;
  std::vector<float> variance_;  // per pixel: the recent variance of one sample's channel mean
  std::unique_ptr<thread_pool> pool_;
  std::vector<double> pass_means_;
  path_stats stats_;
  integrator_settings resolved_;
  bool uses_cache_ = false;
  int spp_ = 0;                   // passes in the image
  std::uint64_t next_pass_ = 0;   // passes traced (the image's, the pilot's cache passes, trials)
  std::uint64_t rival_pass_ = 0;  // the pilot's rivals' passes
  double seconds_ = 0.0;          // all passes' time, the pilot's included
  bool piloting_ = false;
  double pilot_seconds_ = 0.0, pilot_spent_ = 0.0, pilot_ratio_ = 0.0;
  double judge_from_ = 0.0, judge_until_ = 0.0;  // the pilot's window judged (its seconds)
  double judged_seconds_ = 0.0;                  // the cache's judged seconds, every window
  pilot_tally pilot_cache_, scratch_;
  pilot_result pilot_result_ = pilot_result::none;
  std::vector<pilot_entry> pilot_report_, tuning_report_;
  std::vector<tuning_entry> tuning_;  // the tuning window's candidates, the configured first
  double tune_from_ = 0.0, trial_budget_ = 0.0, trial_spent_ = 0.0;
  bool retuned_ = false;
  bool budgeted_ = false;  // set_time_budget has been called
};

// Mean squared difference over pixels and channels.
inline double mean_squared_difference(const image& a, const image& b) {
  double s = 0.0;
  for (std::size_t i = 0; i < a.pixels.size(); ++i) {
    const glm::dvec3 d = glm::dvec3(a.pixels[i]) - glm::dvec3(b.pixels[i]);
    s += glm::dot(d, d);
  }
  return s / (3.0 * double(a.pixels.size()));
}

}  // namespace render
