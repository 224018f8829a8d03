// Typed identifiers shared by every module (Cartographer-style SubmapId).
// Thread-safety: plain values.
#pragma once

#include <compare>
#include <cstdint>
#include <functional>
#include <string>

namespace adit::core {

// A robot inside one map server. The server assigns a dense id to each robot name.
struct RobotId {
  int32_t value = -1;
  auto operator<=>(const RobotId&) const = default;
};

// Submap `index` of robot `robot`; indices are dense and start at 0 per robot.
struct SubmapId {
  int32_t robot = 0;
  int64_t index = 0;
  auto operator<=>(const SubmapId&) const = default;
  std::string ToString() const { return std::to_string(robot) + "/" + std::to_string(index); }
};

// A constraint of the pose graph.
struct ConstraintId {
  int64_t value = -1;
  auto operator<=>(const ConstraintId&) const = default;
};

}  // namespace adit::core

template <>
struct std::hash<adit::core::SubmapId> {
  size_t operator()(const adit::core::SubmapId& id) const noexcept {
    return std::hash<int64_t>()(id.index * 1000003 + id.robot);
  }
};
template <>
struct std::hash<adit::core::ConstraintId> {
  size_t operator()(const adit::core::ConstraintId& id) const noexcept {
    return std::hash<int64_t>()(id.value);
  }
};
