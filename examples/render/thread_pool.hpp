// A persistent pool of worker threads for the renderer's passes and the stage merges: the
// threads start once, then each run() hands every thread (the caller is thread 0) the same job
// and returns when all have finished it. No allocation per run. An exception in the job (on
// any thread) is rethrown by run() once every thread has finished. Waiting threads spin for
// up to ~0.2 ms on an atomic copy of the state before they block: a pass of a small image
// lasts about a millisecond, and waking a blocked thread can take a tenth of that or more.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace render {

class thread_pool {
 public:
  explicit thread_pool(int threads) : threads_(threads < 1 ? 1 : threads) {
    for (int t = 1; t < threads_; ++t) workers_.emplace_back([this, t] { work(t); });
  }
  ~thread_pool() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    wake_.notify_all();
    for (auto& w : workers_) w.join();
  }
  thread_pool(const thread_pool&) = delete;
  thread_pool& operator=(const thread_pool&) = delete;

  int size() const { return threads_; }

  // job(thread) on every thread at once; returns when all calls have returned.
  void run(const std::function<void(int)>& job) {
    if (threads_ == 1) return job(0);
    {
      std::lock_guard<std::mutex> lock(mutex_);
      job_ = &job;
      pending_ = threads_ - 1;
      error_ = nullptr;
      ++generation_;
    }
    wake_.notify_all();
    std::exception_ptr mine;
    try {
      job(0);
    } catch (...) {
      mine = std::current_exception();
    }
    spin_until([this] { return pending_.load(std::memory_order_acquire) == 0; });
    std::unique_lock<std::mutex> lock(mutex_);
    done_.wait(lock, [this] { return pending_ == 0; });  // the workers never outlive the job
    job_ = nullptr;
    if (mine) std::rethrow_exception(mine);
    if (error_) std::rethrow_exception(error_);
  }

  // The executor smc::merge_stage takes: f(i) for i in [0, n), spread over the threads.
  template <typename F>
  void operator()(std::size_t n, F&& f) {
    const std::function<void(int)> job = [&](int t) {
      for (std::size_t i = std::size_t(t); i < n; i += std::size_t(threads_)) f(i);
    };
    run(job);
  }

 private:
  void work(int t) {
    unsigned long seen = 0;
    for (;;) {
      const std::function<void(int)>* job;
      spin_until([&] { return generation_.load(std::memory_order_acquire) != seen; });
      {
        std::unique_lock<std::mutex> lock(mutex_);
        wake_.wait(lock, [&] { return stop_ || generation_ != seen; });
        if (stop_) return;
        seen = generation_;
        job = job_;
      }
      std::exception_ptr failed;
      try {
        (*job)(t);
      } catch (...) {
        failed = std::current_exception();
      }
      {
        std::lock_guard<std::mutex> lock(mutex_);
        if (failed && !error_) error_ = failed;
        if (--pending_ == 0) done_.notify_one();
      }
    }
  }

  // Spins while !ready() for at most ~0.2 ms; the caller then checks under the mutex anyway.
  template <typename Ready>
  static void spin_until(Ready ready) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::microseconds(200);
    while (!ready() && std::chrono::steady_clock::now() < until) std::this_thread::yield();
  }

  int threads_;
  std::vector<std::thread> workers_;
  std::mutex mutex_;
  std::condition_variable wake_, done_;
  const std::function<void(int)>* job_ = nullptr;
  // Changed under mutex_ (the condition variables' predicates); atomic so that the spin can
  // read them without it.
  std::atomic<unsigned long> generation_{0};
  std::atomic<int> pending_{0};
  std::exception_ptr error_;
  bool stop_ = false;
};

}  // namespace render
