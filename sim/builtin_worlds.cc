#include "sim/builtin_worlds.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace adit::sim {
namespace {

using Eigen::Vector2d;

constexpr double kResolutionM = 0.02;
constexpr double kMarginM = 1.5;  // rock around the outermost free space

// Axis-aligned corridors by their centre lines.
struct Corridor {
  Vector2d a, b;
  double width_m;
};

Vector2d Lo(const Corridor& c) { return c.a.cwiseMin(c.b).array() - c.width_m / 2; }
Vector2d Hi(const Corridor& c) { return c.a.cwiseMax(c.b).array() + c.width_m / 2; }

// A world of solid rock around the corridors' bounding box, the corridors carved out.
World CarveCorridors(const std::vector<Corridor>& corridors) {
  Vector2d lo = Lo(corridors.front()), hi = Hi(corridors.front());
  for (const Corridor& c : corridors) {
    lo = lo.cwiseMin(Lo(c));
    hi = hi.cwiseMax(Hi(c));
  }
  World world(lo.array() - kMarginM, hi.array() + kMarginM, kResolutionM);
  world.Fill();
  for (const Corridor& c : corridors) world.ClearRectangle(Lo(c), Hi(c));
  return world;
}

// Door recesses (carved into the wall) and boxes / cabinets (against it) along both walls of
// each corridor, at seeded positions, kept clear of the corridor's ends (junctions and corners).
void AddWallFeatures(const std::vector<Corridor>& corridors, const WallFeatureOptions& options,
                     uint64_t seed, World* world) {
  if (!(options.mean_spacing_m > 0)) return;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  for (const Corridor& c : corridors) {
    const Vector2d along = (c.b - c.a).normalized();
    const Vector2d across(-along.y(), along.x());
    const double length = (c.b - c.a).norm();
    const double keep_clear = c.width_m * 1.5;
    for (double s = keep_clear + options.mean_spacing_m * u01(rng); s < length - keep_clear;
         s += options.mean_spacing_m * (0.5 + u01(rng))) {
      const double side = u01(rng) < 0.5 ? -1.0 : 1.0;
      const Vector2d wall = c.a + s * along + side * (c.width_m / 2) * across;
      const bool recess = u01(rng) < 0.6;
      // Only against solid wall (not in the opening of a junction), over the feature's extent.
      const Vector2d rock = wall + side * 0.1 * across;
      if (!world->IsOccupied(rock - 0.8 * along) || !world->IsOccupied(rock + 0.8 * along)) continue;
      if (recess) {
        const double half = 0.4 + 0.3 * u01(rng);
        const Vector2d p = wall + side * options.recess_depth_m * across;
        const Vector2d q0 = wall - half * along, q1 = p + half * along;
        world->ClearRectangle(q0.cwiseMin(q1), q0.cwiseMax(q1));
      } else {
        const double size = options.box_size_m * (0.6 + 0.6 * u01(rng));
        const double depth = std::min(size, c.width_m * 0.25);
        const Vector2d p = wall - side * depth * across;
        const Vector2d q0 = wall - size / 2 * along, q1 = p + size / 2 * along;
        world->AddFilledRectangle(q0.cwiseMin(q1), q0.cwiseMax(q1));
      }
    }
  }
}

std::vector<Corridor> Polyline(const std::vector<Vector2d>& points, double width_m) {
  std::vector<Corridor> out;
  for (size_t i = 0; i + 1 < points.size(); ++i) out.push_back({points[i], points[i + 1], width_m});
  return out;
}

core::Pose2 StartFacing(const Vector2d& start, const Vector2d& toward) {
  const Vector2d d = toward - start;
  return core::Pose2(start.x(), start.y(), std::atan2(d.y(), d.x()));
}

SimWorld Assemble(std::string name, const std::vector<Corridor>& corridors,
                  const WallFeatureOptions* features, uint64_t seed, const Vector2d& start,
                  std::vector<Vector2d> route) {
  World world = CarveCorridors(corridors);
  if (features != nullptr) AddWallFeatures(corridors, *features, seed, &world);
  const core::Pose2 start_pose = StartFacing(start, route.front());
  return SimWorld{std::move(name), std::move(world), start_pose, std::move(route)};
}

struct Entry {
  BuiltinWorldInfo info;
  std::function<SimWorld(uint64_t)> make;
};

const std::vector<Entry>& Registry() {
  static const std::vector<Entry> registry = {
      {{"corridor_loop",
        "a 40 m corridor ending in an 18 x 12 m loop of corridors (the Sieg Hall shape of seed 000 "
        "Fig. 1); route: the corridor, once round the loop, back"},
       [](uint64_t seed) { return MakeCorridorLoop({}, seed); }},
      {{"nested_loops",
        "a 30 x 20 m ring of corridors with a cross corridor making a 17 x 20 m loop inside it "
        "(seed 000 Fig. 4/10); route: the outer loop, then the inner loop"},
       [](uint64_t seed) { return MakeNestedLoops({}, seed); }},
      {{"parallel_hallways",
        "three alike parallel 30 m hallways joined at both ends (Groundhog Fig. 7); route: a "
        "serpentine through all three, back along the end corridor to the first"},
       [](uint64_t seed) { return MakeParallelHallways({}, seed); }},
      {{"mine_grid",
        "a room-and-pillar mine: 3 x 2 rough 6 m pillars between 4 m roadways, nearly "
        "featureless; route: round the outer roadways, then through the middle one"},
       [](uint64_t seed) { return MakeMineGrid({}, seed); }},
  };
  return registry;
}

}  // namespace

SimWorld MakeCorridorLoop(const CorridorLoopOptions& o, uint64_t seed) {
  const double l = o.corridor_length_m, w = o.loop_width_m, h = o.loop_height_m;
  const std::vector<Corridor> corridors = {
      {{0, 0}, {l + w, 0}, o.corridor_width_m},
      {{l + w, 0}, {l + w, -h}, o.corridor_width_m},
      {{l + w, -h}, {l, -h}, o.corridor_width_m},
      {{l, -h}, {l, 0}, o.corridor_width_m},
  };
  return Assemble("corridor_loop", corridors, &o.features, seed, {0, 0},
                  {{l + w, 0}, {l + w, -h}, {l, -h}, {l, 0}, {0, 0}});
}

SimWorld MakeNestedLoops(const NestedLoopsOptions& o, uint64_t seed) {
  const double w = o.outer_width_m, h = o.outer_height_m, c = o.inner_width_m;
  std::vector<Corridor> corridors = Polyline({{0, 0}, {w, 0}, {w, h}, {0, h}, {0, 0}}, o.corridor_width_m);
  corridors.push_back({{c, 0}, {c, h}, o.corridor_width_m});
  return Assemble("nested_loops", corridors, &o.features, seed, {0, 0},
                  {{w, 0}, {w, h}, {0, h}, {0, 0}, {c, 0}, {c, h}, {0, h}, {0, 0}});
}

SimWorld MakeParallelHallways(const ParallelHallwaysOptions& o, uint64_t seed) {
  const int n = std::max(o.hallways, 2);
  const double l = o.length_m, s = o.spacing_m, top = s * (n - 1);
  std::vector<Corridor> corridors = {{{0, 0}, {0, top}, o.corridor_width_m},
                                     {{l, 0}, {l, top}, o.corridor_width_m}};
  std::vector<Vector2d> route;
  for (int i = 0; i < n; ++i) {
    corridors.push_back({{0, s * i}, {l, s * i}, o.corridor_width_m});
    const bool rightwards = i % 2 == 0;
    if (i > 0) route.push_back({rightwards ? 0.0 : l, s * i});
    route.push_back({rightwards ? l : 0.0, s * i});
  }
  // Back along the end corridor to the first hallway, and along it to the start.
  const double end_x = route.back().x();
  route.push_back({end_x, 0});
  if (end_x != 0.0) route.push_back({0, 0});
  if (end_x == 0.0) route.push_back({l, 0});
  return Assemble("parallel_hallways", corridors, &o.features, seed, {0, 0}, std::move(route));
}

SimWorld MakeMineGrid(const MineGridOptions& o, uint64_t seed) {
  const double pitch = o.pillar_size_m + o.roadway_width_m;
  const double w = pitch * o.pillars_x, h = pitch * o.pillars_y, r = o.roadway_width_m;
  World world(Vector2d(-r / 2 - kMarginM, -r / 2 - kMarginM),
              Vector2d(w + r / 2 + kMarginM, h + r / 2 + kMarginM), kResolutionM);
  world.Fill();
  world.ClearRectangle({-r / 2, -r / 2}, {w + r / 2, h + r / 2});
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> jitter(-o.roughness_m, o.roughness_m);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  for (int i = 0; i < o.pillars_x; ++i) {
    for (int j = 0; j < o.pillars_y; ++j) {
      const Vector2d lo(pitch * i + r / 2 + jitter(rng), pitch * j + r / 2 + jitter(rng));
      const Vector2d hi(pitch * (i + 1) - r / 2 + jitter(rng), pitch * (j + 1) - r / 2 + jitter(rng));
      world.AddFilledRectangle(lo, hi);
      // Rough rock: low bumps along the four sides, about one per 2 m.
      for (int k = 0; k < int(4 * o.pillar_size_m / 2); ++k) {
        const double t = u01(rng), len = 0.3 + 0.7 * u01(rng), depth = o.roughness_m * u01(rng) * 2;
        const int side = int(u01(rng) * 4) % 4;
        const Vector2d size = hi - lo;
        Vector2d a, b;
        if (side == 0) a = {lo.x() + t * size.x(), lo.y() - depth}, b = {a.x() + len, lo.y()};
        if (side == 1) a = {lo.x() + t * size.x(), hi.y()}, b = {a.x() + len, hi.y() + depth};
        if (side == 2) a = {lo.x() - depth, lo.y() + t * size.y()}, b = {lo.x(), a.y() + len};
        if (side == 3) a = {hi.x(), lo.y() + t * size.y()}, b = {hi.x() + depth, a.y() + len};
        world.AddFilledRectangle(a.cwiseMin(b), a.cwiseMax(b));
      }
    }
  }
  const double mid = pitch * std::floor(o.pillars_y / 2.0);
  return SimWorld{"mine_grid", std::move(world), core::Pose2(0, 0, 0),
                  {{w, 0}, {w, h}, {0, h}, {0, 0}, {0, mid}, {w, mid}}};
}

std::vector<BuiltinWorldInfo> BuiltinWorlds() {
  std::vector<BuiltinWorldInfo> out;
  for (const Entry& e : Registry()) out.push_back(e.info);
  return out;
}

absl::StatusOr<SimWorld> MakeBuiltinWorld(std::string_view name, uint64_t seed) {
  std::vector<std::string> names;
  for (const Entry& e : Registry()) {
    if (e.info.name == name) return e.make(seed);
    names.push_back(e.info.name);
  }
  return absl::NotFoundError(absl::StrCat("unknown world '", std::string(name), "' (built-in worlds: ",
                                          absl::StrJoin(names, ", "), "; or a MAP.yaml path)"));
}

double RouteLength(const SimWorld& world) {
  double length = 0;
  Vector2d at = world.start.translation();
  for (const Vector2d& p : world.route) {
    length += (p - at).norm();
    at = p;
  }
  return length;
}

}  // namespace adit::sim
