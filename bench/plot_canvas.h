// An 8-bit grey canvas for the benches' charts (bench/neff_plot, bench/soak_plot): pixels,
// Bresenham lines (optionally dashed) and 3×5-pixel digit glyphs drawn at scale 2; the image is
// a core::MapImage for core::WritePng. Header-only.
// Thread-safety: a Canvas is used by one thread.
#pragma once

#include <cstdint>
#include <cstdlib>
#include <string>

#include "core/map_io.h"

namespace adit::bench {

class Canvas {
 public:
  Canvas(int width, int height) {
    image_.width = width;
    image_.height = height;
    image_.pixels.assign(size_t(width) * size_t(height), 255);
  }
  int width() const { return image_.width; }
  int height() const { return image_.height; }
  const core::MapImage& image() const { return image_; }

  void Set(int x, int y, uint8_t v) {
    if (x >= 0 && y >= 0 && x < image_.width && y < image_.height) {
      image_.pixels[size_t(y) * size_t(image_.width) + size_t(x)] = v;
    }
  }
  // `dash` > 0: dashes and gaps of that many pixels.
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
  // Digits, '.' and '-' at scale 2 (6×10 pixels per glyph, 2 pixels apart), top-left at (x, y);
  // other characters are blank.
  void Text(int x, int y, const std::string& text) {
    for (const char c : text) {
      for (int row = 0; row < 5; ++row)
        for (int col = 0; col < 3; ++col)
          if (Glyph(c, row) & (4 >> col))
            for (int k = 0; k < 4; ++k) Set(x + 2 * col + k % 2, y + 2 * row + k / 2, 0);
      x += 8;
    }
  }

 private:
  // One row of a glyph, 3 bits (MSB left).
  static int Glyph(char c, int row) {
    static const int kDigits[10][5] = {{7, 5, 5, 5, 7}, {2, 6, 2, 2, 7}, {7, 1, 7, 4, 7},
                                       {7, 1, 7, 1, 7}, {5, 5, 7, 1, 1}, {7, 4, 7, 1, 7},
                                       {7, 4, 7, 5, 7}, {7, 1, 1, 1, 1}, {7, 5, 7, 5, 7},
                                       {7, 5, 7, 1, 7}};
    if (c == '.') return row == 4 ? 2 : 0;
    if (c == '-') return row == 2 ? 7 : 0;
    if (c >= '0' && c <= '9') return kDigits[c - '0'][row];
    return 0;
  }
  core::MapImage image_;
};

}  // namespace adit::bench
