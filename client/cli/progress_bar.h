// The one-line progress bar of `adit run` and `adit rbpf` on stderr (drawn only when enabled,
// i.e. on a terminal): scans done, scans per second, × real time, one extra count (submaps,
// resamplings) and the time left. Redrawn at most every 200 ms, and at the last scan.
// Thread-safety: none; one caller.
#pragma once

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <string>

namespace adit::cli {

class ProgressBar {
 public:
  using Clock = std::chrono::steady_clock;
  // `count_label` names the extra count of Update ("submaps").
  ProgressBar(bool enabled, int64_t total, double data_seconds, std::string count_label = "submaps")
      : enabled_(enabled), total_(total), data_seconds_(data_seconds),
        count_label_(std::move(count_label)), start_(Clock::now()) {}
  void Update(int64_t done, int64_t count) {
    if (!enabled_) return;
    const auto now = Clock::now();
    if (done != total_ && now - last_ < std::chrono::milliseconds(200)) return;
    last_ = now;
    const double elapsed = std::chrono::duration<double>(now - start_).count();
    const double rate = elapsed > 0 ? done / elapsed : 0;
    const double eta = rate > 0 ? (total_ - done) / rate : 0;
    const double realtime = elapsed > 0 && total_ > 0 ? data_seconds_ * done / total_ / elapsed : 0;
    const int width = 30;
    const int filled = total_ > 0 ? int(width * done / total_) : width;
    std::fprintf(stderr, "\r[%-*s] %lld/%lld scans  %.0f scans/s  %.0fx real time  %lld %s  ETA %.0f s ",
                 width, std::string(filled, '#').c_str(), (long long)done, (long long)total_, rate,
                 realtime, (long long)count, count_label_.c_str(), eta);
    if (done == total_) std::fprintf(stderr, "\n");
  }
  // A one-line note for a phase without a bar (the server catching up).
  void Note(const char* text) const {
    if (enabled_) std::fprintf(stderr, "%s\n", text);
  }

 private:
  bool enabled_;
  int64_t total_;
  double data_seconds_;
  std::string count_label_;
  Clock::time_point start_, last_;
};

}  // namespace adit::cli
