#include "bench/soak_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>

#include "bench/plot_canvas.h"

namespace adit::bench {
namespace {

constexpr int kWidth = 900, kPanelHeight = 170;
constexpr int kLeft = 70, kRight = 16, kTop = 12, kBottom = 30, kGap = 14;

// 3 significant digits at most, no exponent ("1234", "12.5", "0.031").
std::string Label(double v) {
  char text[32];
  if (v >= 100 || v == 0) {
    std::snprintf(text, sizeof(text), "%.0f", v);
  } else if (v >= 10) {
    std::snprintf(text, sizeof(text), "%.1f", v);
  } else if (v >= 1) {
    std::snprintf(text, sizeof(text), "%.2f", v);
  } else {
    std::snprintf(text, sizeof(text), "%.3f", v);
  }
  return text;
}

}  // namespace

core::MapImage SoakPlot(const std::vector<double>& t_s, const std::vector<std::vector<double>>& series) {
  const int panels = std::max<int>(1, int(series.size()));
  const int height = kTop + panels * kPanelHeight + (panels - 1) * kGap + kBottom;
  Canvas canvas(kWidth, height);
  const int x0 = kLeft, x1 = kWidth - kRight;
  const double t_end = t_s.empty() ? 1.0 : std::max(1e-9, t_s.back());
  const auto px = [&](double t) {
    return x0 + int(std::lround(double(x1 - x0) * std::clamp(t / t_end, 0.0, 1.0)));
  };
  for (int p = 0; p < int(series.size()); ++p) {
    const std::vector<double>& values = series[size_t(p)];
    const int top = kTop + p * (kPanelHeight + kGap), bottom = top + kPanelHeight;
    double max = 0;
    for (double v : values) {
      if (std::isfinite(v)) max = std::max(max, v);
    }
    const double y_max = max > 0 ? max : 1.0;
    const auto py = [&](double v) {
      return bottom - int(std::lround(double(bottom - top) * std::clamp(v / y_max, 0.0, 1.0)));
    };
    for (const double f : {0.25, 0.5, 0.75, 1.0}) canvas.Line(x0, py(f * y_max), x1, py(f * y_max), 225);
    canvas.Line(x0, bottom, x1, bottom, 0);
    canvas.Line(x0, bottom, x0, top, 0);
    canvas.Text(x0 - 16, bottom - 5, "0");
    const std::string top_label = Label(y_max);
    canvas.Text(x0 - 8 - 8 * int(top_label.size()), top - 5 + 2, top_label);
    for (size_t i = 1; i < values.size() && i < t_s.size(); ++i) {
      canvas.Line(px(t_s[i - 1]), py(values[i - 1]), px(t_s[i]), py(values[i]), 0);
    }
  }
  const int axis = kTop + panels * kPanelHeight + (panels - 1) * kGap;
  for (int k = 0; k <= 4; ++k) {
    const double t = t_end * double(k) / 4;
    const std::string label = std::to_string(int64_t(std::llround(t)));
    canvas.Line(px(t), axis, px(t), axis + 4, 0);
    canvas.Text(std::clamp(px(t) - int(label.size()) * 4, 0, kWidth - 8 * int(label.size())), axis + 8,
                label);
  }
  return canvas.image();
}

}  // namespace adit::bench
