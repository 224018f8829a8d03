#include "bench/neff_plot.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "bench/plot_canvas.h"

namespace adit::bench {
namespace {

constexpr int kWidth = 900, kHeight = 300;
constexpr int kLeft = 44, kRight = 12, kTop = 10, kBottom = 30;

}  // namespace

core::MapImage NeffPlot(const std::vector<double>& neff_fraction, const std::vector<bool>& resampled,
                        double threshold_fraction) {
  Canvas canvas(kWidth, kHeight);
  const int x0 = kLeft, x1 = kWidth - kRight, y0 = kHeight - kBottom, y1 = kTop;
  const size_t n = neff_fraction.size();
  const auto px = [&](size_t i) {
    return x0 + int(std::lround(double(x1 - x0) * double(i) / double(std::max<size_t>(1, n - 1))));
  };
  const auto py = [&](double f) {
    return y0 - int(std::lround(double(y0 - y1) * std::clamp(f, 0.0, 1.0)));
  };
  for (const double f : {0.25, 0.5, 0.75, 1.0}) canvas.Line(x0, py(f), x1, py(f), 225);
  canvas.Line(x0, py(threshold_fraction), x1, py(threshold_fraction), 110, 4);
  canvas.Line(x0, y0, x1, y0, 0);
  canvas.Line(x0, y0, x0, y1, 0);
  canvas.Text(x0 - 16, py(0.0) - 5, "0");
  canvas.Text(x0 - 32, py(0.5) - 5, "0.5");
  canvas.Text(x0 - 16, py(1.0) - 5, "1");
  for (int k = 0; k <= 4 && n > 1; ++k) {
    const size_t i = (n - 1) * size_t(k) / 4;
    const std::string label = std::to_string(i);
    canvas.Line(px(i), y0, px(i), y0 + 4, 0);
    canvas.Text(std::clamp(px(i) - int(label.size()) * 4, 0, kWidth - 8 * int(label.size())), y0 + 8,
                label);
  }
  for (size_t i = 0; i < n && i < resampled.size(); ++i) {
    if (resampled[i]) canvas.Line(px(i), y0 - 1, px(i), y0 - 6, 90);
  }
  for (size_t i = 1; i < n; ++i) {
    canvas.Line(px(i - 1), py(neff_fraction[i - 1]), px(i), py(neff_fraction[i]), 0);
  }
  return canvas.image();
}

}  // namespace adit::bench
