// Exploration grids drawn as text for the tests: '#' occupied, '.' free, '?' unknown; the first
// line is the top row (highest y). Cell (0, 0) has its corner at the origin.
#pragma once

#include <string>
#include <vector>

#include "frontend/exploration/exploration_grid.h"

namespace adit::exploration::testing {

inline ExplorationGrid GridFromArt(const std::vector<std::string>& rows,
                                   double resolution_m = 0.1) {
  core::GridGeometry g;
  g.resolution_m = resolution_m;
  g.height = int(rows.size());
  g.width = int(rows.front().size());
  std::vector<CellState> cells(size_t(g.width) * size_t(g.height), CellState::kUnknown);
  for (int r = 0; r < g.height; ++r) {
    const int y = g.height - 1 - r;
    for (int x = 0; x < g.width; ++x) {
      const char c = x < int(rows[r].size()) ? rows[r][x] : '?';
      cells[size_t(y) * size_t(g.width) + size_t(x)] = c == '#'   ? CellState::kOccupied
                                                       : c == '.' ? CellState::kFree
                                                                  : CellState::kUnknown;
    }
  }
  return ExplorationGrid(g, std::move(cells));
}

// A rows × cols block of one character.
inline std::vector<std::string> Block(int rows, int cols, char c) {
  return std::vector<std::string>(size_t(rows), std::string(size_t(cols), c));
}

// Draws `c` over [x0, x1] × [r0, r1] (columns, rows of the art).
inline void Fill(std::vector<std::string>* art, int r0, int r1, int x0, int x1, char c) {
  for (int r = r0; r <= r1; ++r) {
    for (int x = x0; x <= x1; ++x) (*art)[size_t(r)][size_t(x)] = c;
  }
}

}  // namespace adit::exploration::testing
