#include "bench/neff_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <string>

namespace adit::bench {
namespace {

constexpr int kWidth = 900, kHeight = 300;
constexpr int kLeft = 44, kRight = 12, kTop = 10, kBottom = 30;

// 3×5 glyphs of the digits and the point, one row per 3 bits (MSB left).
int Glyph(char c, int row) {
  static const int kDigits[10][5] = {{7, 5, 5, 5, 7}, {2, 6, 2, 2, 7}, {7, 1, 7, 4, 7},
                                     {7, 1, 7, 1, 7}, {5, 5, 7, 1, 1}, {7, 4, 7, 1, 7},
                                     {7, 4, 7, 5, 7}, {7, 1, 1, 1, 1}, {7, 5, 7, 5, 7},
                                     {7, 5, 7, 1, 7}};
  if (c == '.') return row == 4 ? 2 : 0;
  if (c >= '0' && c <= '9') return kDigits[c - '0'][row];
  return 0;
}

struct Canvas {
  core::MapImage image;
  Canvas() {
    image.width = kWidth;
    image.height = kHeight;
    image.pixels.assign(size_t(kWidth) * kHeight, 255);
  }
  void Set(int x, int y, uint8_t v) {
    if (x >= 0 && y >= 0 && x < kWidth && y < kHeight) image.pixels[size_t(y) * kWidth + x] = v;
  }
  void Line(int x0, int y0, int x1, int y1, uint8_t v, int dash = 0) {
    const int dx = std::abs(x1 - x0), dy = -std::abs(y1 - y0);
    const int sx = x0 < x1 ? 1 : -1, sy = y0 < y1 ? 1 : -1;
    int err = dx + dy, n = 0;
    for (;;) {
      if (dash == 0 || (n / dash) % 2 == 0) Set(x0, y0, v);
      ++n;
      if (x0 == x1 && y0 == y1) break;
      const int e2 = 2 * err;
      if (e2 >= dy) { err += dy; x0 += sx; }
      if (e2 <= dx) { err += dx; y0 += sy; }
    }
  }
  // Text at scale 2 (6×10 pixels per glyph, 2 pixels apart), top-left at (x, y).
  void Text(int x, int y, const std::string& text) {
    for (const char c : text) {
      for (int row = 0; row < 5; ++row)
        for (int col = 0; col < 3; ++col)
          if (Glyph(c, row) & (4 >> col))
            for (int k = 0; k < 4; ++k) Set(x + 2 * col + k % 2, y + 2 * row + k / 2, 0);
      x += 8;
    }
  }
};

}  // namespace

core::MapImage NeffPlot(const std::vector<double>& neff_fraction, const std::vector<bool>& resampled,
                        double threshold_fraction) {
  Canvas canvas;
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
  return canvas.image;
}

}  // namespace adit::bench
