#include "backend/planning/cspace.h"

#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>

#include "absl/strings/str_cat.h"

namespace adit::backend::planning {
namespace {

int FloorDiv(int a, int b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

}  // namespace

double DistanceToRectangle(const Eigen::Vector2d& u, double hx, double hy) {
  const double dx = std::max(0.0, std::abs(u.x()) - hx);
  const double dy = std::max(0.0, std::abs(u.y()) - hy);
  return std::hypot(dx, dy);
}

FootprintContact ContactAt(const CostGrid& grid, const FootprintOptions& footprint, double x_m,
                           double y_m, double theta_rad) {
  const double res = grid.geometry.resolution_m;
  const double hx = 0.5 * footprint.length_m, hy = 0.5 * footprint.width_m;
  const int r = int(std::ceil((footprint.circumscribed_radius_m() + res) / res));
  const Eigen::Array2i c = grid.CellOf(Eigen::Vector2d(x_m, y_m));
  const double cs = std::cos(theta_rad), sn = std::sin(theta_rad);
  FootprintContact contact;
  contact.distance_m = std::numeric_limits<double>::infinity();
  for (int iy = c.y() - r; iy <= c.y() + r; ++iy) {
    for (int ix = c.x() - r; ix <= c.x() + r; ++ix) {
      const float cost = grid.At(ix, iy);
      if (cost <= 0) continue;
      const Eigen::Vector2d o = grid.CellCenter(ix, iy) - Eigen::Vector2d(x_m, y_m);
      const Eigen::Vector2d u(cs * o.x() + sn * o.y(), -sn * o.x() + cs * o.y());
      const double d = DistanceToRectangle(u, hx, hy);
      if (cost >= kLethalCost) {
        if (d < contact.distance_m) contact = {d, ix, iy, contact.terrain};
        continue;
      }
      if (d > footprint.clearance_m) continue;
      const bool under_wheel = d == 0 && std::abs(u.y()) >= hy - footprint.wheel_bar_width_m;
      contact.terrain = std::max(
          contact.terrain, cost * float(under_wheel ? footprint.wheel_weight : 1.0));
    }
  }
  return contact;
}

absl::Status FootprintOptions::Validate() const {
  if (!(length_m > 0) || !std::isfinite(length_m)) return absl::InvalidArgumentError("length_m: must be > 0");
  if (!(width_m > 0) || !std::isfinite(width_m)) return absl::InvalidArgumentError("width_m: must be > 0");
  if (!(wheel_bar_width_m >= 0 && 2 * wheel_bar_width_m <= width_m)) {
    return absl::InvalidArgumentError("wheel_bar_width_m: must be in [0, width_m / 2]");
  }
  if (!(clearance_m >= 0) || !std::isfinite(clearance_m)) {
    return absl::InvalidArgumentError("clearance_m: must be >= 0");
  }
  if (!(wheel_weight >= 1) || !std::isfinite(wheel_weight)) {
    return absl::InvalidArgumentError("wheel_weight: must be >= 1");
  }
  return absl::OkStatus();
}

double FootprintOptions::circumscribed_radius_m() const {
  return std::hypot(0.5 * length_m, 0.5 * width_m) + clearance_m;
}

FootprintKernels::FootprintKernels(const FootprintOptions& fp, int heading_bins,
                                   double resolution_m) {
  const int n = std::max(1, heading_bins);
  const int r0 = int(std::ceil(fp.circumscribed_radius_m() / resolution_m)) + 2;
  const double hx = 0.5 * fp.length_m, hy = 0.5 * fp.width_m;
  // A pose is looked up by its cell: its true position is up to half a cell diagonal from the
  // cell centre the kernel is centred on, so the ring grows by that much.
  const double ring_m = fp.clearance_m + resolution_m * std::sqrt(0.5);
  const double half_bin = std::numbers::pi / n;
  kernels_.resize(size_t(n));
  for (int k = 0; k < n; ++k) {
    const double center = BinHeadingOf(k, n);
    std::vector<KernelCell>& kernel = kernels_[size_t(k)];
    for (int dy = -r0; dy <= r0; ++dy) {
      for (int dx = -r0; dx <= r0; ++dx) {
        const Eigen::Vector2d o(dx * resolution_m, dy * resolution_m);
        float weight = 0;
        for (double theta : {center - 0.999 * half_bin, center, center + 0.999 * half_bin}) {
          const double c = std::cos(theta), s = std::sin(theta);
          const Eigen::Vector2d u(c * o.x() + s * o.y(), -s * o.x() + c * o.y());  // robot frame
          if (DistanceToRectangle(u, hx, hy) > ring_m) continue;
          const bool under_wheel = std::abs(u.x()) <= hx && std::abs(u.y()) <= hy &&
                                   std::abs(u.y()) >= hy - fp.wheel_bar_width_m;
          weight = std::max(weight, under_wheel ? float(fp.wheel_weight) : 1.0f);
        }
        if (weight > 0) {
          kernel.push_back({dx, dy, weight});
          radius_cells_ = std::max({radius_cells_, std::abs(dx), std::abs(dy)});
        }
      }
    }
    std::stable_sort(kernel.begin(), kernel.end(),
                     [](const KernelCell& a, const KernelCell& b) { return a.weight > b.weight; });
  }
}

double FootprintKernels::BinHeadingOf(int bin, int bins) {
  return std::remainder(2.0 * std::numbers::pi * bin / bins, 2.0 * std::numbers::pi);
}

int FootprintKernels::BinOf(double theta_rad) const {
  const int n = heading_bins();
  const double t = theta_rad / (2.0 * std::numbers::pi) * n;
  const int b = int(std::lround(t)) % n;
  return b < 0 ? b + n : b;
}

double FootprintKernels::BinHeading(int bin) const { return BinHeadingOf(bin, heading_bins()); }

CSpace::CSpace(const FootprintOptions& footprint, int heading_bins, int tile_cells)
    : footprint_(footprint),
      kernels_(footprint, heading_bins, 0.05),
      tile_cells_(std::max(8, tile_cells)),
      grid_(std::make_shared<CostGrid>()) {}

void CSpace::Update(std::shared_ptr<const CostGrid> grid, uint64_t version) {
  UpdateImpl(std::move(grid), version, nullptr);
}

void CSpace::Update(std::shared_ptr<const CostGrid> grid, uint64_t version,
                    const std::vector<CellBox>& changed) {
  UpdateImpl(std::move(grid), version, &changed);
}

CellBox CSpace::SourceWindow(int tx, int ty) const {
  const int r = kernels_.radius_cells();
  const int x0 = (tx + tile_x0_) * tile_cells_ - offset_x_ - r;
  const int y0 = (ty + tile_y0_) * tile_cells_ - offset_y_ - r;
  return {x0, y0, x0 + tile_cells_ + 2 * r - 1, y0 + tile_cells_ + 2 * r - 1};
}

void CSpace::UpdateImpl(std::shared_ptr<const CostGrid> grid, uint64_t version,
                        const std::vector<CellBox>* changed) {
  const core::GridGeometry& g = grid->geometry;
  bool aligned = have_lattice_ && g.resolution_m == lattice_resolution_m_;
  Eigen::Vector2d cells = Eigen::Vector2d::Zero();
  if (aligned) {
    cells = (g.origin_m - lattice_origin_m_) / g.resolution_m;
    aligned = std::abs(cells.x() - std::round(cells.x())) < 1e-6 &&
              std::abs(cells.y() - std::round(cells.y())) < 1e-6;
  }
  if (!aligned) {
    tiles_.clear();
    have_lattice_ = true;
    lattice_origin_m_ = g.origin_m;
    if (g.resolution_m != lattice_resolution_m_) {
      kernels_ = FootprintKernels(footprint_, kernels_.heading_bins(), g.resolution_m);
    }
    lattice_resolution_m_ = g.resolution_m;
    cells = Eigen::Vector2d::Zero();
  }
  grid_ = std::move(grid);
  version_ = version;
  offset_x_ = int(std::lround(cells.x()));
  offset_y_ = int(std::lround(cells.y()));
  tile_x0_ = FloorDiv(offset_x_, tile_cells_);
  tile_y0_ = FloorDiv(offset_y_, tile_cells_);
  tiles_x_ = g.width == 0 ? 0 : FloorDiv(offset_x_ + g.width - 1, tile_cells_) - tile_x0_ + 1;
  tiles_y_ = g.height == 0 ? 0 : FloorDiv(offset_y_ + g.height - 1, tile_cells_) - tile_y0_ + 1;
  Precompute();
  // Keep the tiles whose source window did not change; drop the rest. With `changed`, the
  // kept tiles' hashes stay those of their (unchanged) windows.
  dense_.assign(size_t(tiles_x_) * tiles_y_, nullptr);
  std::unordered_map<int64_t, std::unique_ptr<Tile>> kept;
  for (int ty = 0; ty < tiles_y_ && !tiles_.empty(); ++ty) {
    for (int tx = 0; tx < tiles_x_; ++tx) {
      auto it = tiles_.find(WorldKey(tx, ty));
      if (it == tiles_.end()) continue;
      if (changed != nullptr) {
        // Untouched windows are kept unread; a window that meets a changed box is compared
        // (the boxes are whole blocks: the cells that changed may lie outside the window).
        const CellBox window = SourceWindow(tx, ty);
        if (std::any_of(changed->begin(), changed->end(),
                        [&](const CellBox& box) { return box.Intersects(window); }) &&
            it->second->source_hash != SourceHash(tx, ty)) {
          continue;
        }
      } else if (it->second->source_hash != SourceHash(tx, ty)) {
        continue;
      }
      dense_[size_t(ty) * tiles_x_ + tx] = it->second.get();
      kept.emplace(it->first, std::move(it->second));
    }
  }
  tiles_ = std::move(kept);
}

int64_t CSpace::WorldKey(int tx, int ty) const {
  return (int64_t(tx + tile_x0_) << 32) ^ int64_t(uint32_t(ty + tile_y0_));
}

void CSpace::Precompute() {
  const int w = grid_->width(), h = grid_->height();
  lethal_integral_.assign(size_t(w + 1) * (h + 1), 0);
  partial_integral_.assign(size_t(w + 1) * (h + 1), 0);
  for (int iy = 0; iy < h; ++iy) {
    for (int ix = 0; ix < w; ++ix) {
      const float c = grid_->cost[grid_->Index(ix, iy)];
      const size_t i = size_t(iy + 1) * (w + 1) + (ix + 1);
      const size_t up = size_t(iy) * (w + 1) + (ix + 1);
      lethal_integral_[i] = (c >= kLethalCost) + lethal_integral_[i - 1] + lethal_integral_[up] -
                            lethal_integral_[up - 1];
      partial_integral_[i] = (c > 0 && c < kLethalCost) + partial_integral_[i - 1] +
                             partial_integral_[up] - partial_integral_[up - 1];
    }
  }
}

// Cells counted in [x0, x1] x [y0, y1] (inclusive, clamped to the grid).
int64_t CSpace::Count(const std::vector<int32_t>& integral, int x0, int y0, int x1, int y1) const {
  const int w = grid_->width(), h = grid_->height();
  x0 = std::max(x0, 0), y0 = std::max(y0, 0), x1 = std::min(x1, w - 1), y1 = std::min(y1, h - 1);
  if (x0 > x1 || y0 > y1) return 0;
  auto at = [&](int x, int y) { return int64_t(integral[size_t(y) * (w + 1) + x]); };
  return at(x1 + 1, y1 + 1) - at(x0, y1 + 1) - at(x1 + 1, y0) + at(x0, y0);
}

uint64_t CSpace::SourceHash(int tx, int ty) const {
  const CellBox window = SourceWindow(tx, ty);
  uint64_t hash = 1469598103934665603ull;
  for (int y = window.y0; y <= window.y1; ++y) {
    for (int x = window.x0; x <= window.x1; ++x) {
      const float c = grid_->At(x, y);
      uint32_t bits;
      std::memcpy(&bits, &c, sizeof bits);
      hash = (hash ^ bits) * 1099511628211ull;
    }
  }
  return hash;
}

void CSpace::BuildTile(int tx, int ty, Tile* tile) const {
  const int n = kernels_.heading_bins();
  const int t = tile_cells_;
  const int r = kernels_.radius_cells();
  const double res = grid_->geometry.resolution_m;
  const int a_in = int(std::floor(footprint_.inscribed_radius_m() / (res * std::sqrt(2.0))));
  tile->cost.assign(size_t(t) * t * n, kLethal);
  tile->min_cost.assign(size_t(t) * t, kLethal);
  const int w = grid_->width(), h = grid_->height();
  auto square_area = [&](int ix, int iy, int a) {
    const int x0 = std::max(ix - a, 0), x1 = std::min(ix + a, w - 1);
    const int y0 = std::max(iy - a, 0), y1 = std::min(iy + a, h - 1);
    return int64_t(x1 - x0 + 1) * (y1 - y0 + 1);
  };
  for (int ly = 0; ly < t; ++ly) {
    for (int lx = 0; lx < t; ++lx) {
      const int ix = (tx + tile_x0_) * t + lx - offset_x_;
      const int iy = (ty + tile_y0_) * t + ly - offset_y_;
      if (!grid_->Contains(ix, iy)) continue;  // outside the map: lethal
      uint8_t* out = &tile->cost[(size_t(ly) * t + lx) * n];
      // Outside the grid counts as lethal: a square not wholly inside the grid has lethal cells.
      const int64_t side_in = int64_t(2 * a_in + 1) * (2 * a_in + 1);
      if (Count(lethal_integral_, ix - a_in, iy - a_in, ix + a_in, iy + a_in) > 0 ||
          square_area(ix, iy, a_in) < side_in) {
        continue;  // a lethal cell inside the inscribed disc: every heading collides
      }
      const int64_t side = int64_t(2 * r + 1) * (2 * r + 1);
      if (square_area(ix, iy, r) == side &&
          Count(lethal_integral_, ix - r, iy - r, ix + r, iy + r) == 0 &&
          Count(partial_integral_, ix - r, iy - r, ix + r, iy + r) == 0) {
        std::fill(out, out + n, uint8_t{0});
        tile->min_cost[size_t(ly) * t + lx] = 0;
        continue;
      }
      uint8_t lowest = kLethal;
      for (int b = 0; b < n; ++b) {
        float m = 0;
        for (const KernelCell& k : kernels_.Kernel(b)) {
          m = std::max(m, k.weight * grid_->At(ix + k.dx, iy + k.dy));
          if (m >= kLethalCost) break;
        }
        out[b] = m >= kLethalCost ? kLethal : uint8_t(std::min(254.0f, std::round(m * 254.0f)));
        lowest = std::min(lowest, out[b]);
      }
      tile->min_cost[size_t(ly) * t + lx] = lowest;
    }
  }
}

CSpace::Tile* CSpace::TileFor(int tx, int ty) {
  Tile*& slot = dense_[size_t(ty) * tiles_x_ + tx];
  if (slot != nullptr) return slot;
  if (max_tiles_ > 0 && int64_t(tiles_.size()) >= max_tiles_) {
    tiles_dropped_ += int64_t(tiles_.size());
    tiles_.clear();
    std::fill(dense_.begin(), dense_.end(), nullptr);
  }
  const auto t0 = std::chrono::steady_clock::now();
  auto tile = std::make_unique<Tile>();
  tile->source_hash = SourceHash(tx, ty);
  BuildTile(tx, ty, tile.get());
  ++tiles_built_;
  build_seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  slot = tile.get();
  tiles_[WorldKey(tx, ty)] = std::move(tile);
  return slot;
}

uint8_t CSpace::Cost(int ix, int iy, int bin) {
  if (!grid_->Contains(ix, iy)) return kLethal;
  const int wx = ix + offset_x_, wy = iy + offset_y_;
  const int tx = FloorDiv(wx, tile_cells_), ty = FloorDiv(wy, tile_cells_);
  const Tile* tile = TileFor(tx - tile_x0_, ty - tile_y0_);
  const int lx = wx - tx * tile_cells_, ly = wy - ty * tile_cells_;
  return tile->cost[(size_t(ly) * tile_cells_ + lx) * size_t(heading_bins()) + size_t(bin)];
}

uint8_t CSpace::MinCost(int ix, int iy) {
  if (!grid_->Contains(ix, iy)) return kLethal;
  const int wx = ix + offset_x_, wy = iy + offset_y_;
  const int tx = FloorDiv(wx, tile_cells_), ty = FloorDiv(wy, tile_cells_);
  const Tile* tile = TileFor(tx - tile_x0_, ty - tile_y0_);
  return tile->min_cost[size_t(wy - ty * tile_cells_) * tile_cells_ + size_t(wx - tx * tile_cells_)];
}

uint8_t CSpace::CostAt(double x_m, double y_m, double theta_rad) {
  const Eigen::Array2i c = grid_->CellOf(Eigen::Vector2d(x_m, y_m));
  return Cost(c.x(), c.y(), kernels_.BinOf(theta_rad));
}

uint8_t CSpace::MarginCost(double x_m, double y_m, double theta_rad) const {
  const double res = grid_->geometry.resolution_m;
  const Eigen::Array2i c = grid_->CellOf(Eigen::Vector2d(x_m, y_m));
  if (!grid_->Contains(c.x(), c.y())) return kLethal;
  const FootprintContact contact = ContactAt(*grid_, footprint_, x_m, y_m, theta_rad);
  if (contact.Overlaps(res) || contact.terrain >= kLethalCost) return kLethal;
  const double ring_m = footprint_.clearance_m + res * std::sqrt(0.5);
  const double margin = std::clamp(1.0 - contact.distance_m / ring_m, 0.0, 1.0);
  const double cost = std::max(margin, double(contact.terrain));
  return uint8_t(std::min(254.0, std::round(cost * 254.0)));
}

void CSpace::BuildAll() {
  for (int ty = 0; ty < tiles_y_; ++ty) {
    for (int tx = 0; tx < tiles_x_; ++tx) TileFor(tx, ty);
  }
}

int CSpace::tiles_cached() const { return int(tiles_.size()); }

int64_t CSpace::GridBytes(int64_t cells) {
  // The cost grid (a float and an unknown flag per cell), two int32 integral images, the dense
  // tile index (a pointer per 64 x 64 cells, negligible).
  return cells * int64_t(sizeof(float) + 1 + 2 * sizeof(int32_t));
}

int64_t CSpace::MemoryBytes() const {
  const int64_t tile_bytes = TileBytes(heading_bins(), tile_cells_);
  const int64_t grid_cells = grid_ != nullptr ? int64_t(grid_->cost.size()) : 0;
  return GridBytes(grid_cells) + int64_t(tiles_.size()) * tile_bytes;
}

}  // namespace adit::backend::planning
