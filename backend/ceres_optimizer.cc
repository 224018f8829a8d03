#include "backend/ceres_optimizer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>
#include <numeric>
#include <vector>

#include <ceres/autodiff_cost_function.h>
#include <ceres/ceres.h>

#include "absl/strings/str_cat.h"
#include "backend/pose_graph.h"
#include "backend/robust_baselines.h"
#include "core/covariance.h"

namespace adit::backend {
namespace {

using Clock = std::chrono::steady_clock;

// Analytic residual r = U·e and Jacobians of e = t2v(Z⁻¹·(X_a⁻¹·X_b)):
//   l    = R_aᵀ (t_b − t_a) − t_z,  e_t = R_zᵀ l = R(θ_a+θ_z)ᵀ (t_b − t_a) − R_zᵀ t_z
//   e_θ  = wrap(θ_b − θ_a − θ_z)
//   ∂e_t/∂t_a = −R(θ_a+θ_z)ᵀ, ∂e_t/∂t_b = R(θ_a+θ_z)ᵀ, ∂e_t/∂θ_a = ∂R(θ_a+θ_z)ᵀ/∂θ · (t_b − t_a)
//   ∂e_θ/∂θ_a = −1, ∂e_θ/∂θ_b = 1.
class PoseGraph2dCostFunction final : public ceres::SizedCostFunction<3, 3, 3> {
 public:
  PoseGraph2dCostFunction(const core::Pose2& z, const Eigen::Matrix3d& information)
      : zx_(z.x()), zy_(z.y()), zth_(z.theta()), u_(core::UpperCholesky(information)) {
    const double cz = std::cos(zth_), sz = std::sin(zth_);
    ezx_ = cz * zx_ + sz * zy_;   // R_zᵀ t_z
    ezy_ = -sz * zx_ + cz * zy_;
  }

  bool Evaluate(double const* const* p, double* r, double** jac) const override {
    const double* a = p[0];
    const double* b = p[1];
    const double phi = a[2] + zth_;
    const double c = std::cos(phi), s = std::sin(phi);
    const double dx = b[0] - a[0], dy = b[1] - a[1];
    double e[3];
    e[0] = c * dx + s * dy - ezx_;
    e[1] = -s * dx + c * dy - ezy_;
    e[2] = core::NormalizeAngle(b[2] - a[2] - zth_);
    const Eigen::Matrix3d& u = u_;
    r[0] = u(0, 0) * e[0] + u(0, 1) * e[1] + u(0, 2) * e[2];
    r[1] = u(1, 1) * e[1] + u(1, 2) * e[2];
    r[2] = u(2, 2) * e[2];
    if (jac == nullptr) return true;
    // de/db (row-major 3x3): [[c, s, 0], [-s, c, 0], [0, 0, 1]]; de/da = [[-c, -s, de0], [s, -c,
    // de1], [0, 0, -1]] with de0 = -s dx + c dy, de1 = -c dx - s dy.
    const double de0 = -s * dx + c * dy;
    const double de1 = -c * dx - s * dy;
    if (jac[1] != nullptr) {
      double* j = jac[1];
      j[0] = u(0, 0) * c - u(0, 1) * s;
      j[1] = u(0, 0) * s + u(0, 1) * c;
      j[2] = u(0, 2);
      j[3] = -u(1, 1) * s;
      j[4] = u(1, 1) * c;
      j[5] = u(1, 2);
      j[6] = 0;
      j[7] = 0;
      j[8] = u(2, 2);
    }
    if (jac[0] != nullptr) {
      double* j = jac[0];
      j[0] = -u(0, 0) * c + u(0, 1) * s;
      j[1] = -u(0, 0) * s - u(0, 1) * c;
      j[2] = u(0, 0) * de0 + u(0, 1) * de1 - u(0, 2);
      j[3] = u(1, 1) * s;
      j[4] = -u(1, 1) * c;
      j[5] = u(1, 1) * de1 - u(1, 2);
      j[6] = 0;
      j[7] = 0;
      j[8] = -u(2, 2);
    }
    return true;
  }

 private:
  double zx_, zy_, zth_, ezx_, ezy_;
  Eigen::Matrix3d u_;
};

// The same residual written plainly for automatic differentiation (the reference in tests).
struct AutoDiffResidual {
  AutoDiffResidual(const core::Pose2& z, const Eigen::Matrix3d& information)
      : z_(z), u_(core::UpperCholesky(information)) {}
  template <typename T>
  bool operator()(const T* a, const T* b, T* r) const {
    using std::cos;
    using std::sin;
    const T ca = cos(a[2]), sa = sin(a[2]);
    const T dx = b[0] - a[0], dy = b[1] - a[1];
    const T lx = ca * dx + sa * dy - T(z_.x());
    const T ly = -sa * dx + ca * dy - T(z_.y());
    const double cz = std::cos(z_.theta()), sz = std::sin(z_.theta());
    T e[3];
    e[0] = cz * lx + sz * ly;
    e[1] = -sz * lx + cz * ly;
    const T d = b[2] - a[2] - T(z_.theta());
    const double two_pi = 2 * std::numbers::pi;
    e[2] = d - two_pi * ceres::floor((d + std::numbers::pi) / two_pi);
    for (int i = 0; i < 3; ++i) {
      r[i] = T(0);
      for (int k = i; k < 3; ++k) r[i] += u_(i, k) * e[k];
    }
    return true;
  }
  core::Pose2 z_;
  Eigen::Matrix3d u_;
};

// See SolveOptions::quadratic_stop_relative_decrease.
class QuadraticRegimeStop final : public ceres::IterationCallback {
 public:
  explicit QuadraticRegimeStop(double relative_decrease) : relative_decrease_(relative_decrease) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& s) override {
    if (s.iteration > 0 && s.step_is_successful && std::abs(s.relative_decrease - 1.0) < 0.05 &&
        s.cost_change >= 0 && s.cost_change < relative_decrease_ * s.cost) {
      return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    }
    return ceres::SOLVER_CONTINUE;
  }

 private:
  double relative_decrease_;
};

}  // namespace

ceres::CostFunction* CreatePoseGraph2dCostFunction(const core::Pose2& from_to,
                                                   const Eigen::Matrix3d& information) {
  return new PoseGraph2dCostFunction(from_to, information);
}

ceres::CostFunction* CreateAutoDiffPoseGraph2dCostFunction(const core::Pose2& from_to,
                                                           const Eigen::Matrix3d& information) {
  return new ceres::AutoDiffCostFunction<AutoDiffResidual, 3, 3, 3>(
      new AutoDiffResidual(from_to, information));
}

struct CeresOptimizer::Impl {
  struct Node {
    double x[3] = {0, 0, 0};
    int index = 0;            // dense, in insertion order
    bool user_fixed = false;
    bool constant = false;    // current state in the problem
    bool in_window = false;   // scratch of a local solve
  };
  struct Entry {
    Constraint constraint;
    Node* from = nullptr;
    Node* to = nullptr;
    ceres::ResidualBlockId block = nullptr;
  };

  explicit Impl(const CeresOptimizerOptions& options) : problem(MakeProblemOptions(options)) {}
  static ceres::Problem::Options MakeProblemOptions(const CeresOptimizerOptions& options) {
    ceres::Problem::Options o;
    o.enable_fast_removal = options.fast_removal;
    o.cost_function_ownership = ceres::TAKE_OWNERSHIP;
    o.loss_function_ownership = ceres::TAKE_OWNERSHIP;
    o.manifold_ownership = ceres::TAKE_OWNERSHIP;
    // Inputs are validated by AddConstraint; Ceres' per-block checks cost time on big graphs.
    o.disable_all_safety_checks = true;
    return o;
  }

  // Fixes the gauge: each component without a user-fixed node gets its smallest id held constant.
  void UpdateGauge() {
    std::vector<Node*> by_index(nodes.size());
    for (auto& [id, node] : nodes) by_index[node.index] = &node;
    std::vector<int> parent(nodes.size());
    std::iota(parent.begin(), parent.end(), 0);
    auto find = [&](int i) {
      while (parent[i] != i) {
        parent[i] = parent[parent[i]];
        i = parent[i];
      }
      return i;
    };
    for (const auto& [id, entry] : constraints) {
      const int ra = find(entry.from->index), rb = find(entry.to->index);
      if (ra != rb) parent[ra] = rb;
    }
    // Per root: does the component hold a user-fixed node; its first node in id order.
    std::vector<char> has_fixed(nodes.size(), 0);
    std::vector<Node*> first(nodes.size(), nullptr);
    for (auto& [id, node] : nodes) {  // id order
      const int root = find(node.index);
      if (node.user_fixed) has_fixed[root] = 1;
      if (first[root] == nullptr) first[root] = &node;
    }
    for (auto& [id, node] : nodes) {
      const int root = find(node.index);
      const bool want = node.user_fixed || (!has_fixed[root] && first[root] == &node);
      if (want != node.constant) {
        if (want) {
          problem.SetParameterBlockConstant(node.x);
        } else {
          problem.SetParameterBlockVariable(node.x);
        }
        node.constant = want;
      }
    }
  }

  static double Chi2Term(const Entry& entry) {
    const core::Pose2 a(entry.from->x[0], entry.from->x[1], entry.from->x[2]);
    const core::Pose2 b(entry.to->x[0], entry.to->x[1], entry.to->x[2]);
    const Eigen::Vector3d e = ConstraintError(a, b, entry.constraint.from_to);
    return e.dot(entry.constraint.information * e);
  }

  double Chi2() const {
    double chi2 = 0;
    for (const auto& [id, entry] : constraints) chi2 += Chi2Term(entry);
    return chi2;
  }

  // What makes χ² not finite: the first node whose pose is not, else the first constraint whose
  // term is not ("" when χ² is finite after all).
  std::string NonFinite() const {
    for (const auto& [id, node] : nodes) {
      if (!std::isfinite(node.x[0]) || !std::isfinite(node.x[1]) || !std::isfinite(node.x[2])) {
        return absl::StrCat("the pose of node ", id.ToString());
      }
    }
    for (const auto& [id, entry] : constraints) {
      if (!std::isfinite(Chi2Term(entry))) {
        return absl::StrCat("the χ² of constraint ", id.value, " (",
                            entry.constraint.from.ToString(), " -> ",
                            entry.constraint.to.ToString(), ")");
      }
    }
    return "";
  }

  std::map<core::SubmapId, Node> nodes;  // std::map: stable addresses for Ceres
  std::map<core::ConstraintId, Entry> constraints;
  ceres::Problem problem;
};

CeresOptimizer::CeresOptimizer(const CeresOptimizerOptions& options)
    : impl_(std::make_unique<Impl>(options)) {}
CeresOptimizer::~CeresOptimizer() = default;

void CeresOptimizer::SetPose(const core::SubmapId& id, const core::Pose2& pose) {
  auto [it, inserted] = impl_->nodes.try_emplace(id);
  Impl::Node& node = it->second;
  node.x[0] = pose.x();
  node.x[1] = pose.y();
  node.x[2] = pose.theta();
  if (inserted) {
    node.index = static_cast<int>(impl_->nodes.size()) - 1;
    impl_->problem.AddParameterBlock(node.x, 3);
  }
}

absl::Status CeresOptimizer::SetFixed(const core::SubmapId& id, bool fixed) {
  const auto it = impl_->nodes.find(id);
  if (it == impl_->nodes.end()) return absl::NotFoundError(absl::StrCat("no node ", id.ToString()));
  it->second.user_fixed = fixed;
  return absl::OkStatus();
}

absl::Status CeresOptimizer::AddConstraint(const Constraint& c, const RobustLoss& loss) {
  if (impl_->constraints.count(c.id)) {
    return absl::AlreadyExistsError(absl::StrCat("constraint ", c.id.value, " already added"));
  }
  const auto a = impl_->nodes.find(c.from), b = impl_->nodes.find(c.to);
  if (a == impl_->nodes.end() || b == impl_->nodes.end()) {
    return absl::NotFoundError(absl::StrCat("constraint ", c.id.value, ": node ",
                                            (a == impl_->nodes.end() ? c.from : c.to).ToString(),
                                            " not added"));
  }
  if (a == b) return absl::InvalidArgumentError(absl::StrCat("constraint ", c.id.value, ": self-loop"));
  if (!core::IsSymmetricPositiveDefinite(c.information) || !c.from_to.IsFinite()) {
    return absl::InvalidArgumentError(
        absl::StrCat("constraint ", c.id.value, ": information not SPD or measurement not finite"));
  }
  if (loss.kind != RobustLoss::Kind::kNone && !(loss.scale > 0)) {
    return absl::InvalidArgumentError(absl::StrCat("constraint ", c.id.value, ": loss scale must be > 0"));
  }
  ceres::LossFunction* loss_function = nullptr;
  switch (loss.kind) {
    case RobustLoss::Kind::kNone: break;
    case RobustLoss::Kind::kHuber: loss_function = new ceres::HuberLoss(loss.scale); break;
    case RobustLoss::Kind::kCauchy: loss_function = new ceres::CauchyLoss(loss.scale); break;
    case RobustLoss::Kind::kDcs: loss_function = NewDcsLoss(loss.scale); break;
  }
  Impl::Entry entry;
  entry.constraint = c;
  entry.from = &a->second;
  entry.to = &b->second;
  entry.block = impl_->problem.AddResidualBlock(CreatePoseGraph2dCostFunction(c.from_to, c.information),
                                                loss_function, a->second.x, b->second.x);
  impl_->constraints.emplace(c.id, std::move(entry));
  return absl::OkStatus();
}

absl::Status CeresOptimizer::RemoveConstraint(const core::ConstraintId& id) {
  const auto it = impl_->constraints.find(id);
  if (it == impl_->constraints.end()) {
    return absl::NotFoundError(absl::StrCat("no constraint ", id.value));
  }
  impl_->problem.RemoveResidualBlock(it->second.block);
  impl_->constraints.erase(it);
  return absl::OkStatus();
}

bool CeresOptimizer::HasConstraint(const core::ConstraintId& id) const {
  return impl_->constraints.count(id) > 0;
}

absl::StatusOr<SolveSummary> CeresOptimizer::Solve(const SolveOptions& options) {
  if (options.max_iterations < 0 || options.num_threads < 1 || !(options.function_tolerance >= 0) ||
      !(options.initial_trust_region_radius > 0)) {
    return absl::InvalidArgumentError("invalid solve options");
  }
  const auto start = Clock::now();
  SolveSummary out;
  impl_->UpdateGauge();
  out.initial_chi2 = impl_->Chi2();
  if (!std::isfinite(out.initial_chi2)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "solve: ", impl_->NonFinite(),
        " is not finite before the solve (a pose, measurement or information too large?)"));
  }
  if (impl_->constraints.empty() || options.max_iterations == 0) {
    out.final_chi2 = out.initial_chi2;
    out.converged = impl_->constraints.empty();
    out.message = impl_->constraints.empty() ? "no constraints" : "no iterations allowed";
    out.seconds = std::chrono::duration<double>(Clock::now() - start).count();
    return out;
  }
  ceres::Solver::Options o;
  o.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  o.sparse_linear_algebra_library_type = options.sparse_library == SolveOptions::SparseLibrary::kEigen
                                            ? ceres::EIGEN_SPARSE
                                            : ceres::SUITE_SPARSE;
  o.minimizer_type = ceres::TRUST_REGION;
  o.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  o.initial_trust_region_radius = options.initial_trust_region_radius;
  o.max_trust_region_radius = std::max(1e16, options.initial_trust_region_radius);
  o.max_num_iterations = options.max_iterations;
  o.function_tolerance = options.function_tolerance;
  o.gradient_tolerance = options.gradient_tolerance;
  o.parameter_tolerance = options.parameter_tolerance;
  o.max_solver_time_in_seconds = options.max_time_s;
  o.num_threads = options.num_threads;
  o.minimizer_progress_to_stdout = false;
  o.logging_type = ceres::SILENT;
  QuadraticRegimeStop quadratic_stop(options.quadratic_stop_relative_decrease);
  if (options.quadratic_stop_relative_decrease > 0) o.callbacks.push_back(&quadratic_stop);
  // A local solve holds every node outside the window for this solve only.
  std::vector<Impl::Node*> held;
  if (!options.variable_nodes.empty()) {
    for (const core::SubmapId& id : options.variable_nodes) {
      if (const auto it = impl_->nodes.find(id); it != impl_->nodes.end()) it->second.in_window = true;
    }
    bool any_free = false;
    for (auto& [id, node] : impl_->nodes) {
      if (node.constant) continue;
      if (node.in_window) {
        any_free = true;
      } else {
        impl_->problem.SetParameterBlockConstant(node.x);
        held.push_back(&node);
      }
      node.in_window = false;
    }
    for (const core::SubmapId& id : options.variable_nodes) {
      if (const auto it = impl_->nodes.find(id); it != impl_->nodes.end()) it->second.in_window = false;
    }
    if (!any_free) {  // nothing in the window may move
      for (Impl::Node* node : held) impl_->problem.SetParameterBlockVariable(node->x);
      out.final_chi2 = out.initial_chi2;
      out.converged = true;
      out.message = "no free node in the window";
      out.seconds = std::chrono::duration<double>(Clock::now() - start).count();
      return out;
    }
  }
  ceres::Solver::Summary summary;
  ceres::Solve(o, &impl_->problem, &summary);
  for (Impl::Node* node : held) impl_->problem.SetParameterBlockVariable(node->x);
  if (summary.termination_type == ceres::FAILURE) {
    return absl::InternalError(absl::StrCat("ceres: ", summary.message));
  }
  for (auto& [id, node] : impl_->nodes) node.x[2] = core::NormalizeAngle(node.x[2]);
  out.final_chi2 = impl_->Chi2();
  if (!std::isfinite(out.final_chi2)) {  // never "converged"
    return absl::InternalError(absl::StrCat("solve: ", impl_->NonFinite(),
                                            " became non-finite (ceres: ", summary.message, ")"));
  }
  out.iterations = std::max(0, static_cast<int>(summary.iterations.size()) - 1);
  out.converged = summary.termination_type == ceres::CONVERGENCE ||
                  summary.termination_type == ceres::USER_SUCCESS;
  out.message = summary.message;
  out.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  return out;
}

absl::StatusOr<core::Pose2> CeresOptimizer::Pose(const core::SubmapId& id) const {
  const auto it = impl_->nodes.find(id);
  if (it == impl_->nodes.end()) return absl::NotFoundError(absl::StrCat("no node ", id.ToString()));
  return core::Pose2(it->second.x[0], it->second.x[1], it->second.x[2]);
}

std::map<core::SubmapId, core::Pose2> CeresOptimizer::Poses() const {
  std::map<core::SubmapId, core::Pose2> out;
  for (const auto& [id, node] : impl_->nodes) {
    out.emplace_hint(out.end(), id, core::Pose2(node.x[0], node.x[1], node.x[2]));
  }
  return out;
}

double CeresOptimizer::Chi2() const { return impl_->Chi2(); }
int CeresOptimizer::num_nodes() const { return static_cast<int>(impl_->nodes.size()); }
int CeresOptimizer::num_constraints() const { return static_cast<int>(impl_->constraints.size()); }

}  // namespace adit::backend
