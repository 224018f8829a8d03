#include "backend/types/constraint.h"

namespace adit::backend {

const char* ToString(ConstraintType type) {
  switch (type) {
    case ConstraintType::kSequential: return "sequential";
    case ConstraintType::kLoopClosure: return "loop_closure";
    case ConstraintType::kInterRobot: return "inter_robot";
    case ConstraintType::kPrior: return "prior";
  }
  return "unknown";
}

const char* ToString(ConstraintStatus status) {
  switch (status) {
    case ConstraintStatus::kActive: return "active";
    case ConstraintStatus::kRejected: return "rejected";
    case ConstraintStatus::kCandidate: return "candidate";
  }
  return "unknown";
}

}  // namespace adit::backend
