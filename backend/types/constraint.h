// The constraint of the graph adit's server keeps (backend, proto conversion, client): its type,
// its status, and a relative-pose measurement with its information matrix. Types only: this
// folder (adit_graph_types) depends on core alone, so the proto conversion and the client use the
// same enums as the back-end instead of mirrors of them.
// Thread-safety: plain value types.
#pragma once

#include <cstdint>

#include <Eigen/Core>

#include "core/ids.h"
#include "core/pose2.h"

namespace adit::backend {

enum class ConstraintType { kSequential = 0, kLoopClosure = 1, kInterRobot = 2, kPrior = 3 };
enum class ConstraintStatus { kActive = 0, kRejected = 1, kCandidate = 2 };

const char* ToString(ConstraintType type);
const char* ToString(ConstraintStatus status);

// A relative-pose constraint: measured pose of `to` in the frame of `from` (g2o's Z_ij).
struct Constraint {
  core::ConstraintId id;
  core::SubmapId from;
  core::SubmapId to;
  core::Pose2 from_to;
  Eigen::Matrix3d information = Eigen::Matrix3d::Identity();
  ConstraintType type = ConstraintType::kSequential;
  ConstraintStatus status = ConstraintStatus::kActive;
  // Loop-closure hypotheses of the data-association search (backend/data_association/): the
  // decision's level in the tree (−1: not a hypothesis), the matching log-likelihood relative to
  // the best alignment of its pair (≤ 0), and the accept cost ½Δχ² − log-likelihood at its last
  // evaluation (its score: accepted while below the reject cost).
  int64_t level = -1;
  double log_likelihood = 0;
  double accept_cost = 0;
};

}  // namespace adit::backend
