// Tests of backend/data_association/ (the lazy search over loop-closure hypotheses) on small
// synthetic pose graphs grown node by node as OptimizeGraphLazy grows them: each node placed by
// its odometry step from the previous estimate, its odometry edge added as a fixed constraint,
// then the loop-closure groups whose newer node it is decided by one Decide call.
#include "backend/data_association/data_association.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <iostream>
#include <map>
#include <numbers>
#include <random>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "backend/ceres_optimizer.h"
#include "backend/pose_graph.h"

namespace adit::backend {

void PrintTo(ConstraintStatus s, std::ostream* os) { *os << ToString(s); }

namespace {

using core::Pose2;
using core::SubmapId;

constexpr double kPi = std::numbers::pi;

// Deterministic on every standard library: mt19937's output is specified, the distributions are not.
class Rng {
 public:
  explicit Rng(uint32_t seed) : gen_(seed) {}
  double Uniform() { return (static_cast<double>(gen_()) + 0.5) / 4294967296.0; }
  double Normal() {  // Box-Muller
    const double u = Uniform(), v = Uniform();
    return std::sqrt(-2.0 * std::log(u)) * std::cos(2.0 * kPi * v);
  }
  int Below(int n) { return static_cast<int>(gen_() % static_cast<uint32_t>(n)); }

 private:
  std::mt19937 gen_;
};

SubmapId Node(int k) { return SubmapId{0, k}; }

Eigen::Matrix3d InformationOf(double sigma_xy, double sigma_theta) {
  return Eigen::Vector3d(1 / (sigma_xy * sigma_xy), 1 / (sigma_xy * sigma_xy),
                         1 / (sigma_theta * sigma_theta))
      .asDiagonal();
}

Constraint MakeConstraint(int64_t id, int from, int to, const Pose2& from_to, const Eigen::Matrix3d& info,
                          ConstraintType type) {
  Constraint c;
  c.id = core::ConstraintId{id};
  c.from = Node(from);
  c.to = Node(to);
  c.from_to = from_to;
  c.information = info;
  c.type = type;
  c.status = ConstraintStatus::kCandidate;
  return c;
}

// Ground truth and noisy odometry of one robot: odometry[k] is the measured step k-1 → k, with
// information[k] the inverse of its covariance.
struct Trajectory {
  std::vector<Pose2> truth;
  std::vector<Pose2> odometry;
  std::vector<Eigen::Matrix3d> information;
};

// Odometry noise of one step: N(0, σ) on (forward, sideways, θ) with the information its inverse,
// and a systematic error: the forward distance scaled (wheel slip).
struct StepNoise {
  double sigma_forward = 0.05, sigma_side = 0.05, sigma_theta = 0.01;
  double forward_scale = 1.0;
};

// Steps are "drive forward 1 m, then turn by turns[k]".
Trajectory MakeTrajectory(const std::vector<double>& turns, const std::vector<StepNoise>& noise, uint32_t seed) {
  Rng rng(seed);
  Trajectory t;
  t.truth.push_back(Pose2());
  t.odometry.push_back(Pose2());
  t.information.push_back(Eigen::Matrix3d::Identity());
  for (size_t k = 0; k < turns.size(); ++k) {
    const StepNoise& n = noise[k];
    const Pose2 step(1.0, 0.0, turns[k]);
    t.truth.push_back(t.truth.back() * step);
    t.odometry.push_back(Pose2(n.forward_scale * step.x() + n.sigma_forward * rng.Normal(),
                               step.y() + n.sigma_side * rng.Normal(),
                               turns[k] + n.sigma_theta * rng.Normal()));
    t.information.push_back(Eigen::Vector3d(1 / (n.sigma_forward * n.sigma_forward), 1 / (n.sigma_side * n.sigma_side),
                                            1 / (n.sigma_theta * n.sigma_theta))
                                .asDiagonal());
  }
  return t;
}

Trajectory MakeTrajectory(const std::vector<double>& turns, const StepNoise& noise, uint32_t seed) {
  return MakeTrajectory(turns, std::vector<StepNoise>(turns.size(), noise), seed);
}

int64_t OdometryId(int k) { return k; }  // edge k-1 → k
constexpr int64_t kFirstClosureId = 100000;

// One search over one optimizer, fed node by node.
class Harness {
 public:
  explicit Harness(const Trajectory& t, const DataAssociationOptions& options = {})
      : trajectory_(t), search_(&optimizer_, options) {}

  // Adds nodes up to and including k (placed by odometry from the previous estimate).
  void AddUpTo(int k) {
    for (; next_ <= k; ++next_) {
      if (next_ == 0) {
        search_.AddNode(Node(0), Pose2());
        continue;
      }
      const Pose2 previous = *optimizer_.Pose(Node(next_ - 1));
      search_.AddNode(Node(next_), previous * trajectory_.odometry[next_]);
      ASSERT_TRUE(search_
                      .AddFixedConstraint(MakeConstraint(OdometryId(next_), next_ - 1, next_,
                                                         trajectory_.odometry[next_],
                                                         trajectory_.information[next_],
                                                         ConstraintType::kSequential))
                      .ok());
    }
  }

  DataAssociation& search() { return search_; }
  CeresOptimizer& optimizer() { return optimizer_; }

  // Against the ground truth (node 0 starts at the true pose).
  double MaxPositionError() const {
    double worst = 0;
    for (int k = 0; k < next_; ++k) {
      const Pose2 p = *optimizer_.Pose(Node(k));
      worst = std::max(worst, (p.translation() - trajectory_.truth[k].translation()).norm());
    }
    return worst;
  }

 private:
  const Trajectory& trajectory_;
  CeresOptimizer optimizer_;
  DataAssociation search_;
  int next_ = 0;
};

ConstraintStatus StatusOf(const DataAssociation& search, int64_t id) {
  const auto it = search.hypotheses().find(core::ConstraintId{id});
  return it == search.hypotheses().end() ? ConstraintStatus::kCandidate : it->second.constraint.status;
}

// Everything the search knows, for failure messages.
std::string Describe(const DataAssociation& search) {
  std::ostringstream out;
  const AssociationStats& s = search.stats();
  out << "stats: levels " << s.levels << " hypotheses " << s.hypotheses << " accepted " << s.accepted
      << " rejected " << s.rejected << " by_upper " << s.accepted_by_upper_bound << " by_lower "
      << s.rejected_by_lower_bound << " exact " << s.exact_evaluations << " solves " << s.solves
      << " conflicts " << s.conflicts << " expansions " << s.expansions << " switches " << s.switches
      << " reaccepted " << s.reaccepted << " bound_cuts " << s.bound_cuts << " leaf " << s.leaf_score
      << "\n";
  for (const auto& [id, r] : search.hypotheses()) {
    out << "  h" << id.value << " " << r.constraint.from.index << "->" << r.constraint.to.index << " level "
        << r.level << " " << ToString(r.constraint.status) << " ll " << r.log_likelihood << " accept_cost "
        << r.accept_cost << (r.cost_exact ? " (exact)" : " (bound)") << (r.conflict ? " CONFLICT" : "")
        << "\n";
  }
  return out.str();
}

std::string Describe(const DecideReport& r) {
  std::ostringstream out;
  out << "report: levels " << r.levels << " accepted " << r.accepted << " rejected " << r.rejected
      << " solves " << r.solves << " expansions " << r.expansions << " switches " << r.switches
      << " bound_cut " << r.bound_cut << " changed " << r.changed_active_set;
  return out.str();
}

// The plain optimum of the odometry plus `closures` (a full solve from the odometry chain).
struct Plain {
  double chi2 = 0;
  std::map<SubmapId, Pose2> poses;
};
Plain PlainOptimum(const Trajectory& t, int nodes, const std::vector<Constraint>& closures) {
  CeresOptimizer optimizer;
  Pose2 pose;
  optimizer.SetPose(Node(0), pose);
  for (int k = 1; k < nodes; ++k) {
    pose = pose * t.odometry[k];
    optimizer.SetPose(Node(k), pose);
    Constraint c = MakeConstraint(OdometryId(k), k - 1, k, t.odometry[k], t.information[k],
                                  ConstraintType::kSequential);
    c.status = ConstraintStatus::kActive;
    EXPECT_TRUE(optimizer.AddConstraint(c).ok());
  }
  for (Constraint c : closures) {
    c.status = ConstraintStatus::kActive;
    EXPECT_TRUE(optimizer.AddConstraint(c).ok());
  }
  SolveOptions o;
  o.max_iterations = 200;
  absl::StatusOr<SolveSummary> s = optimizer.Solve(o);
  EXPECT_TRUE(s.ok());
  return Plain{s.ok() ? s->final_chi2 : 0.0, optimizer.Poses()};
}

// Largest position difference of two estimates of the same nodes, each expressed in the frame of
// its node 0 (gauge-free: the search may move node 0, see UpperBoundAcceptDoesNotMoveAFixedNode).
double MaxPositionDifference(const std::map<SubmapId, Pose2>& a, const std::map<SubmapId, Pose2>& b) {
  const Pose2 a0 = a.at(Node(0)).inverse(), b0 = b.at(Node(0)).inverse();
  double worst = 0;
  for (const auto& [id, pose] : a) {
    worst = std::max(worst, ((a0 * pose).translation() - (b0 * b.at(id)).translation()).norm());
  }
  return worst;
}

// ---------------------------------------------------------------------------------------------
// Square loop: 4 sides × 15 poses (1 m steps), then one more side over the first one again; true
// loop closures i-60 → i every 3 poses of the revisit.

constexpr int kSquareLap = 60;
constexpr int kSquareNodes = 76;  // 0..75: a lap and a side
const Eigen::Matrix3d kClosureInformation = InformationOf(0.1, 0.02);

Trajectory SquareTrajectory() {
  std::vector<double> turns;
  for (int k = 1; k < kSquareNodes; ++k) turns.push_back(k % 15 == 0 ? kPi / 2 : 0.0);
  return MakeTrajectory(turns, StepNoise{0.05, 0.05, 0.01}, /*seed=*/11);
}

// The true relative pose with the closure's own noise.
Constraint TrueClosure(const Trajectory& t, int64_t id, int from, int to, Rng& rng) {
  const Pose2 z = t.truth[from].between(t.truth[to]);
  const Pose2 noisy(z.x() + 0.1 * rng.Normal(), z.y() + 0.1 * rng.Normal(), z.theta() + 0.02 * rng.Normal());
  return MakeConstraint(id, from, to, noisy, kClosureInformation, ConstraintType::kLoopClosure);
}

std::vector<Constraint> SquareTrueClosures(const Trajectory& t) {
  Rng rng(5);
  std::vector<Constraint> out;
  int64_t id = kFirstClosureId;
  for (int i = kSquareLap; i < kSquareNodes; i += 3) out.push_back(TrueClosure(t, id++, i - kSquareLap, i, rng));
  return out;
}

// Random pairs at least 5 m apart in truth (so they really are false), Vertigo's measurement
// N(0, diag(0.3 m, 0.3 m, 10°)) ≈ identity, the true closures' information.
std::vector<Constraint> SquareFalseClosures(const Trajectory& t, int n) {
  Rng rng(17);
  std::vector<Constraint> out;
  int64_t id = kFirstClosureId + 1000;
  while (static_cast<int>(out.size()) < n) {
    const int a = rng.Below(kSquareNodes), b = rng.Below(kSquareNodes);
    if ((t.truth[a].translation() - t.truth[b].translation()).norm() < 5.0) continue;
    const Pose2 z(0.3 * rng.Normal(), 0.3 * rng.Normal(), 10.0 * kPi / 180 * rng.Normal());
    out.push_back(MakeConstraint(id++, std::min(a, b), std::max(a, b), z, kClosureInformation,
                                 ConstraintType::kLoopClosure));
  }
  return out;
}

// Grows the graph to `nodes`, deciding every closure at its newer node (one group each,
// log-likelihood 0) as OptimizeGraphLazy does.
void RunClosures(Harness& h, const std::vector<Constraint>& closures, int nodes) {
  std::map<int, std::vector<std::vector<Hypothesis>>> by_newer;
  for (const Constraint& c : closures) by_newer[static_cast<int>(c.to.index)].push_back({Hypothesis{c, 0.0}});
  for (int k = 0; k < nodes; ++k) {
    h.AddUpTo(k);
    const auto it = by_newer.find(k);
    if (it == by_newer.end()) continue;
    absl::StatusOr<DecideReport> r = h.search().Decide(it->second);
    ASSERT_TRUE(r.ok()) << r.status();
  }
}

// The search without support and without the variance factor (greedy decisions and
// backtracking alone, at the costs these cases were built for): the machinery under test.
DataAssociationOptions PureSearch() {
  DataAssociationOptions o;
  o.require_support = false;
  o.estimate_scale = false;
  o.reject_cost = 12.5;
  return o;
}

TEST(DataAssociationTest, SquareLoopAcceptsEveryTrueClosureAndReachesThePlainOptimum) {
  const Trajectory t = SquareTrajectory();
  const std::vector<Constraint> closures = SquareTrueClosures(t);
  Harness h(t);
  RunClosures(h, closures, kSquareNodes);
  for (const Constraint& c : closures) {
    EXPECT_EQ(StatusOf(h.search(), c.id.value), ConstraintStatus::kActive) << Describe(h.search());
  }
  EXPECT_EQ(h.search().stats().accepted, static_cast<int64_t>(closures.size()));
  EXPECT_EQ(h.search().stats().rejected, 0);
  EXPECT_EQ(h.optimizer().num_constraints(), kSquareNodes - 1 + static_cast<int>(closures.size()));
  ASSERT_TRUE(h.search().Settle(100).ok());
  const Plain plain = PlainOptimum(t, kSquareNodes, closures);
  EXPECT_NEAR(h.optimizer().Chi2(), plain.chi2, 1e-3 * plain.chi2);
  EXPECT_LT(MaxPositionDifference(h.optimizer().Poses(), plain.poses), 0.01);
  // The loop is closed: the revisit lies on the first side again, as in truth (odometry alone is
  // far off).
  auto closure_error = [&](const Pose2& start, const Pose2& end) {
    return (start.between(end).translation() - t.truth[0].between(t.truth[kSquareLap]).translation()).norm();
  };
  Pose2 dead_reckoned;
  for (int k = 1; k <= kSquareLap; ++k) dead_reckoned = dead_reckoned * t.odometry[k];
  EXPECT_GT(closure_error(Pose2(), dead_reckoned), 0.5);
  EXPECT_LT(closure_error(*h.optimizer().Pose(Node(0)), *h.optimizer().Pose(Node(kSquareLap))), 0.15);
}

TEST(DataAssociationTest, SquareLoopRejectsFalseClosuresMostlyByTheLowerBound) {
  const Trajectory t = SquareTrajectory();
  const std::vector<Constraint> good = SquareTrueClosures(t);
  const std::vector<Constraint> bad = SquareFalseClosures(t, 12);
  std::vector<Constraint> all = good;
  all.insert(all.end(), bad.begin(), bad.end());
  Harness h(t);
  RunClosures(h, all, kSquareNodes);
  for (const Constraint& c : good) {
    EXPECT_EQ(StatusOf(h.search(), c.id.value), ConstraintStatus::kActive)
        << "true closure h" << c.id.value << "\n" << Describe(h.search());
  }
  for (const Constraint& c : bad) {
    EXPECT_EQ(StatusOf(h.search(), c.id.value), ConstraintStatus::kRejected)
        << "false closure h" << c.id.value << "\n" << Describe(h.search());
  }
  const AssociationStats& s = h.search().stats();
  EXPECT_EQ(s.accepted, static_cast<int64_t>(good.size()));
  EXPECT_EQ(s.rejected, static_cast<int64_t>(bad.size()));
  EXPECT_GT(s.rejected_by_lower_bound, static_cast<int64_t>(bad.size()) / 2) << Describe(h.search());
  EXPECT_EQ(s.switches, 0);
  // The same optimum as without the false closures.
  ASSERT_TRUE(h.search().Settle(100).ok());
  const Plain plain = PlainOptimum(t, kSquareNodes, good);
  EXPECT_NEAR(h.optimizer().Chi2(), plain.chi2, 1e-3 * plain.chi2);
  EXPECT_LT(MaxPositionDifference(h.optimizer().Poses(), plain.poses), 0.01);
}

// ---------------------------------------------------------------------------------------------
// Groundhog Fig. 7, parallel hallways. The robot drives corridor A east (y = 0, nodes 0..19), turns
// north through a 3-m connecting passage (nodes 20..23) and comes back west along corridor B,
// parallel to A at y = 3 m (nodes 24..43, node 23 + m at x = 20 - m). In the passage the wheels
// slip: its odometry reports 47 % of the distance driven, with a forward σ of 0.6 m per step
// (its information says so), so at the first revisit (B33 over A10) the lateral offset of B is
// known only to about ±1 m and the dead-reckoned estimate puts B at y ≈ 2 m. The matcher proposes
// one group for (A10, B33): alignment "a", the aliased one (B taken to be A: lateral offset 0), with
// the better matching log-likelihood 0, and alignment "b", the true one (offset 3 m), at −2.
// In the corridors the odometry is good (σ 0.03 m and σ_θ per metre as the case says). A
// rotational bias alone made a poor case: the lateral error it causes comes with a heading error
// that the revisit's closure exposes (both alignments measure the relative heading π), so either
// the true alignment fits better, or, with heading noise large enough for the alias to win
// (tried: σ_θ = 0.03 rad/m and turns over-reported by 9 %), the odometry is so loose that the
// later closures are absorbed by bending B and C and no longer contradict the alias.
// The robot then turns south at B's west end into corridor C (x = −1, nodes 44..51), which passes
// the start area: every C node is matched to one of A0..A2 with the true geometry,
// one closure per Decide call. Those closures fit only if B is 3 m north of A.

constexpr int kRevisitA = 10, kRevisitB = 33, kHallwayNodes = 52;
constexpr double kHallwayOffset = 3.0;

struct Hallways {
  Trajectory trajectory;
  Constraint aliased, true_alignment;  // the first revisit's group, A10 → B33
  std::vector<Constraint> later;       // C → start area, true geometry
};

// sigma_theta: heading noise per metre of the corridors (the passage has the same).
Hallways MakeHallways(double sigma_theta) {
  std::vector<double> turns;
  std::vector<StepNoise> noise;
  for (int k = 1; k < kHallwayNodes; ++k) {
    turns.push_back(k == 20 || k == 23 || k == 44 ? kPi / 2 : 0.0);
    StepNoise n{0.03, 0.03, sigma_theta};
    if (k >= 21 && k <= 23) {  // the connecting passage
      n.sigma_forward = 0.6;
      n.forward_scale = 0.47;
    }
    noise.push_back(n);
  }
  Hallways w;
  w.trajectory = MakeTrajectory(turns, noise, /*seed=*/1);
  Rng rng(23);
  int64_t id = kFirstClosureId;
  w.true_alignment = TrueClosure(w.trajectory, id + 1, kRevisitA, kRevisitB, rng);
  w.aliased = w.true_alignment;
  w.aliased.id = core::ConstraintId{id};
  w.aliased.from_to = Pose2(w.true_alignment.from_to.x(), w.true_alignment.from_to.y() - kHallwayOffset,
                            w.true_alignment.from_to.theta());
  id += 2;
  const std::vector<std::pair<int, int>> later = {{0, 45}, {0, 46}, {1, 47}, {0, 48}, {1, 49}, {2, 50}, {0, 51}};
  for (auto [a, c] : later) w.later.push_back(TrueClosure(w.trajectory, id++, a, c, rng));
  return w;
}

struct HallwayRun {
  ConstraintStatus aliased_after_revisit = ConstraintStatus::kCandidate;
  ConstraintStatus true_after_revisit = ConstraintStatus::kCandidate;
  std::string after_revisit;  // Describe() right after the revisit's Decide
  std::vector<DecideReport> reports;
};

// Grows the hallway graph; `group` is what is proposed at the revisit (both alignments, or one).
void RunHallways(Harness& h, const Hallways& w, const std::vector<Hypothesis>& group, HallwayRun* run) {
  std::map<int, std::vector<std::vector<Hypothesis>>> by_newer;
  by_newer[kRevisitB].push_back(group);
  for (const Constraint& c : w.later) by_newer[static_cast<int>(c.to.index)].push_back({Hypothesis{c, 0.0}});
  for (int k = 0; k < kHallwayNodes; ++k) {
    h.AddUpTo(k);
    const auto it = by_newer.find(k);
    if (it == by_newer.end()) continue;
    absl::StatusOr<DecideReport> r = h.search().Decide(it->second);
    ASSERT_TRUE(r.ok()) << r.status();
    run->reports.push_back(*r);
    if (k == kRevisitB) {
      run->aliased_after_revisit = StatusOf(h.search(), w.aliased.id.value);
      run->true_after_revisit = StatusOf(h.search(), w.true_alignment.id.value);
      run->after_revisit = Describe(h.search());
    }
  }
}

std::vector<Hypothesis> BothAlignments(const Hallways& w) {
  return {Hypothesis{w.aliased, 0.0}, Hypothesis{w.true_alignment, -2.0}};
}

// The premise of the case: at the revisit the estimate is ambiguous (each alignment alone fits
// within the reject cost), greedy prefers the aliased one, and the true geometry is the better map
// once the later closures are in.
TEST(DataAssociationTest, ParallelHallwaysBothAlignmentsFitAtTheRevisitAndGreedyPicksTheAlias) {
  const Hallways w = MakeHallways(0.02);
  {
    Harness h(w.trajectory);
    h.AddUpTo(kRevisitB);
    const Pose2 dead_reckoned = h.optimizer().Pose(Node(kRevisitA))->between(*h.optimizer().Pose(Node(kRevisitB)));
    EXPECT_GT(dead_reckoned.y(), 1.0);
    EXPECT_LT(dead_reckoned.y(), 2.5);
  }
  // The search without support (greedy + backtracking only): both fit, the alias is taken.
  DataAssociationOptions defaults = PureSearch();
  for (const Hypothesis& alone : BothAlignments(w)) {
    Harness h(w.trajectory, defaults);
    h.AddUpTo(kRevisitB);
    ASSERT_TRUE(h.search().Decide({{alone}}).ok());
    const HypothesisRecord& r = h.search().hypotheses().at(alone.constraint.id);
    EXPECT_EQ(r.constraint.status, ConstraintStatus::kActive) << Describe(h.search());
    EXPECT_LT(r.accept_cost, defaults.reject_cost) << Describe(h.search());
  }
  Harness h(w.trajectory, defaults);
  h.AddUpTo(kRevisitB);
  ASSERT_TRUE(h.search().Decide({BothAlignments(w)}).ok());
  EXPECT_EQ(StatusOf(h.search(), w.aliased.id.value), ConstraintStatus::kActive) << Describe(h.search());
  EXPECT_EQ(StatusOf(h.search(), w.true_alignment.id.value), ConstraintStatus::kRejected);
  // With support required (the default), the map cannot check the revisit and no partner exists
  // yet: neither alignment acts; both wait as candidates.
  Harness waiting(w.trajectory);
  waiting.AddUpTo(kRevisitB);
  ASSERT_TRUE(waiting.search().Decide({BothAlignments(w)}).ok());
  EXPECT_EQ(StatusOf(waiting.search(), w.aliased.id.value), ConstraintStatus::kCandidate);
  EXPECT_EQ(StatusOf(waiting.search(), w.true_alignment.id.value), ConstraintStatus::kCandidate);
  // With everything in, the true branch scores far better than the aliased one.
  std::vector<Constraint> aliased_branch = w.later, true_branch = w.later;
  aliased_branch.push_back(w.aliased);
  true_branch.push_back(w.true_alignment);
  const Plain a = PlainOptimum(w.trajectory, kHallwayNodes, aliased_branch);
  const Plain b = PlainOptimum(w.trajectory, kHallwayNodes, true_branch);
  EXPECT_GT(-0.5 * b.chi2 - 2.0, -0.5 * a.chi2 + 10.0) << "aliased branch chi2 " << a.chi2 << ", true branch " << b.chi2;
}

struct HallwayCase {
  const char* name;
  double sigma_theta;
  int path_search_max_nodes;
  bool require_support = true;
};

void PrintTo(const HallwayCase& c, std::ostream* os) {
  *os << c.name << " (sigma_theta " << c.sigma_theta << ", path_search_max_nodes " << c.path_search_max_nodes << ")";
}

class ParallelHallwaysTest : public ::testing::TestWithParam<HallwayCase> {};

// The Fig. 7 case itself: greedy takes the alias at the revisit; the later closures contradict it;
// the search must end with the true alignment and every later closure accepted.
TEST_P(ParallelHallwaysTest, GroundhogFig7LaterClosuresRepairTheGreedyAlias) {
  const HallwayCase& param = GetParam();
  const Hallways w = MakeHallways(param.sigma_theta);
  DataAssociationOptions options = param.require_support ? DataAssociationOptions() : PureSearch();
  options.path_search_max_nodes = param.path_search_max_nodes;
  Harness h(w.trajectory, options);
  HallwayRun run;
  RunHallways(h, w, BothAlignments(w), &run);
  if (!param.require_support) {  // greedy took the alias: the repair must be backtracking
    ASSERT_EQ(run.aliased_after_revisit, ConstraintStatus::kActive) << run.after_revisit;
    ASSERT_EQ(run.true_after_revisit, ConstraintStatus::kRejected) << run.after_revisit;
  } else {  // the revisit waited: it is decided once the later closures made the map checkable
    ASSERT_EQ(run.aliased_after_revisit, ConstraintStatus::kCandidate) << run.after_revisit;
  }

  std::vector<Constraint> true_branch = w.later, aliased_branch = w.later;
  true_branch.push_back(w.true_alignment);
  aliased_branch.push_back(w.aliased);
  const Plain best = PlainOptimum(w.trajectory, kHallwayNodes, true_branch);
  const Plain aliased = PlainOptimum(w.trajectory, kHallwayNodes, aliased_branch);
  if (param.require_support && StatusOf(h.search(), w.aliased.id.value) == ConstraintStatus::kCandidate) {
    // Still waiting when the run ends (the noisy passage keeps the map from checking it): the
    // end of the mission decides it with every later closure in.
    ASSERT_TRUE(h.search().DecideWaiting().ok());
  }
  ASSERT_TRUE(h.search().Settle(100).ok());
  EXPECT_NE(StatusOf(h.search(), w.aliased.id.value), ConstraintStatus::kActive);
  EXPECT_EQ(StatusOf(h.search(), w.true_alignment.id.value), ConstraintStatus::kActive);
  int later_active = 0;
  for (const Constraint& c : w.later) later_active += StatusOf(h.search(), c.id.value) == ConstraintStatus::kActive;
  EXPECT_EQ(later_active, static_cast<int>(w.later.size()));
  if (!param.require_support) {
    EXPECT_TRUE(h.search().stats().switches >= 1 || h.search().stats().expansions >= 1);
  } else {
    EXPECT_GE(h.search().stats().supported, 1);  // decided when the map could check it
  }
  EXPECT_GT(h.search().LeafScore(), -0.5 * best.chi2 - 2.0 - 0.1);
  EXPECT_LT(MaxPositionDifference(h.optimizer().Poses(), best.poses), 0.05);
  // The true branch's own optimum is 0.40 m from the truth at the east end (σ_θ = 0.02: the loop
  // A10 → passage → B33 is closed only by "b").
  EXPECT_LT(h.MaxPositionError(), 0.5);
  if (HasFailure()) {
    std::cout << "leaf score " << h.search().LeafScore() << "; true branch (b + every later closure) scores "
              << -0.5 * best.chi2 - 2.0 << " at chi2 " << best.chi2 << "; aliased branch (a + every later closure) "
              << -0.5 * aliased.chi2 << " at chi2 " << aliased.chi2 << "\nafter the revisit: " << run.after_revisit
              << "at the end: " << Describe(h.search());
    for (const DecideReport& r : run.reports) std::cout << "  " << Describe(r) << "\n";
  }
}

INSTANTIATE_TEST_SUITE_P(
    DataAssociation, ParallelHallwaysTest,
    ::testing::Values(HallwayCase{"PreciseCorridors", 0.005, 50000, true},
                      HallwayCase{"NoisyCorridors", 0.02, 50000, true},
                      HallwayCase{"NoisyCorridorsWithoutLowerBound", 0.02, 0, true},
                      HallwayCase{"NoisyCorridorsWithoutLowerBoundOrSupport", 0.02, 0, false}),
    [](const ::testing::TestParamInfo<HallwayCase>& info) { return std::string(info.param.name); });

// Work bounds. The hallway case with the lower bound switched off (path_search_max_nodes = 0: every
// later closure is evaluated exactly and becomes a conflict that names the alias as its suspect, at
// the full reject cost) is one where the search does backtrack: with expansions allowed the first
// later closure makes it reject the alias. With no expansions allowed the same update reports the
// cut and nothing switches.
TEST(DataAssociationTest, ExpansionBoundCutsBacktrackingAndNothingSwitches) {
  const Hallways w = MakeHallways(0.02);
  DataAssociationOptions options = PureSearch();
  options.path_search_max_nodes = 0;
  {
    Harness h(w.trajectory, options);
    HallwayRun run;
    RunHallways(h, w, BothAlignments(w), &run);
    EXPECT_GE(h.search().stats().switches, 1) << Describe(h.search());
    EXPECT_EQ(StatusOf(h.search(), w.aliased.id.value), ConstraintStatus::kRejected);
    EXPECT_EQ(h.search().stats().bound_cuts, 0);
  }
  options.max_expansions_per_update = 0;
  Harness h(w.trajectory, options);
  HallwayRun run;
  RunHallways(h, w, BothAlignments(w), &run);
  int cut = 0;
  for (const DecideReport& r : run.reports) {
    cut += r.bound_cut;
    EXPECT_EQ(r.expansions, 0);
    EXPECT_EQ(r.switches, 0);
  }
  EXPECT_GE(cut, 1);
  EXPECT_EQ(h.search().stats().bound_cuts, cut);
  EXPECT_EQ(h.search().stats().expansions, 0);
  EXPECT_EQ(h.search().stats().switches, 0);
  EXPECT_EQ(StatusOf(h.search(), w.aliased.id.value), ConstraintStatus::kActive) << Describe(h.search());
  EXPECT_GE(h.search().stats().conflicts, 1);
}

// Restore: the decided hypotheses of a finished run, restored into a fresh search over the same
// nodes and fixed constraints, rebuild the same active set without a solve; Settle then reaches
// the original's optimum.
void ExpectRestoreRebuilds(const Trajectory& t, int nodes, Harness& original,
                           const DataAssociationOptions& options = {}) {
  ASSERT_TRUE(original.search().Settle(100).ok());
  Harness restored(t, options);
  restored.AddUpTo(nodes - 1);
  for (const auto& [id, record] : original.search().hypotheses()) {
    ASSERT_TRUE(restored.search().Restore(record).ok()) << "h" << id.value;
  }
  const AssociationStats& s = restored.search().stats();
  EXPECT_EQ(s.solves, 0);
  EXPECT_EQ(s.hypotheses, original.search().stats().hypotheses);
  EXPECT_EQ(s.accepted, original.search().stats().accepted);
  EXPECT_EQ(s.rejected, original.search().stats().rejected);
  EXPECT_EQ(s.levels, original.search().stats().levels);
  EXPECT_EQ(restored.optimizer().num_constraints(), original.optimizer().num_constraints());
  for (const auto& [id, record] : original.search().hypotheses()) {
    EXPECT_EQ(StatusOf(restored.search(), id.value), record.constraint.status) << "h" << id.value;
    EXPECT_EQ(restored.optimizer().HasConstraint(id), record.constraint.status == ConstraintStatus::kActive);
    EXPECT_EQ(restored.search().hypotheses().at(id).level, record.level);
  }
  EXPECT_FALSE(restored.search().settled());
  ASSERT_TRUE(restored.search().Settle(100).ok());
  EXPECT_GE(restored.search().stats().solves, 1);
  EXPECT_NEAR(restored.optimizer().Chi2(), original.optimizer().Chi2(), 1e-4 * original.optimizer().Chi2());
  EXPECT_NEAR(restored.search().LeafScore(), original.search().LeafScore(), 1e-3);
  EXPECT_LT(MaxPositionDifference(restored.optimizer().Poses(), original.optimizer().Poses()), 1e-3);
}

TEST(DataAssociationTest, RestoreRebuildsTheActiveSetWithoutSolvingAndSettlesToTheSameChi2) {
  const Trajectory t = SquareTrajectory();
  std::vector<Constraint> all = SquareTrueClosures(t);
  const std::vector<Constraint> bad = SquareFalseClosures(t, 12);
  all.insert(all.end(), bad.begin(), bad.end());
  Harness original(t);
  RunClosures(original, all, kSquareNodes);
  ASSERT_GT(original.search().stats().accepted, 0);
  ASSERT_GT(original.search().stats().rejected, 0);
  ExpectRestoreRebuilds(t, kSquareNodes, original);
}

TEST(DataAssociationTest, RestoreKeepsAGroupOnOneLevel) {
  // The hallways: the revisit's two alignments share level 0, one of them active.
  const Hallways w = MakeHallways(0.02);
  Harness original(w.trajectory, PureSearch());
  HallwayRun run;
  RunHallways(original, w, BothAlignments(w), &run);
  ASSERT_EQ(original.search().hypotheses().at(w.aliased.id).level,
            original.search().hypotheses().at(w.true_alignment.id).level);
  ExpectRestoreRebuilds(w.trajectory, kHallwayNodes, original, PureSearch());
}

// Malformed input: a group whose constraint names a node not added is an error, and nothing of
// that group is kept (not its valid members either); earlier groups of the same call stay decided.
TEST(DataAssociationTest, MalformedGroupIsAnErrorAndNothingOfItIsKept) {
  const Trajectory t = SquareTrajectory();
  Harness h(t, PureSearch());
  h.AddUpTo(30);
  const int constraints_before = h.optimizer().num_constraints();
  Rng rng(3);
  const Constraint valid = TrueClosure(t, kFirstClosureId, 2, 30, rng);
  Constraint unknown_node = TrueClosure(t, kFirstClosureId + 1, 3, 30, rng);
  unknown_node.to = Node(999);
  absl::StatusOr<DecideReport> r = h.search().Decide({{Hypothesis{valid, 0.0}, Hypothesis{unknown_node, -1.0}}});
  EXPECT_EQ(r.status().code(), absl::StatusCode::kNotFound) << r.status();
  EXPECT_TRUE(h.search().hypotheses().empty());
  EXPECT_EQ(h.search().stats().levels, 0);
  EXPECT_EQ(h.search().stats().hypotheses, 0);
  EXPECT_EQ(h.optimizer().num_constraints(), constraints_before);

  // A self-loop, a duplicate id inside the group, an id of a fixed constraint: errors too.
  Constraint self_loop = valid;
  self_loop.to = self_loop.from;
  EXPECT_EQ(h.search().Decide({{Hypothesis{self_loop, 0.0}}}).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(h.search().Decide({{Hypothesis{valid, 0.0}, Hypothesis{valid, -1.0}}}).status().code(),
            absl::StatusCode::kAlreadyExists);
  Constraint odometry_id = valid;
  odometry_id.id = core::ConstraintId{OdometryId(5)};
  EXPECT_EQ(h.search().Decide({{Hypothesis{odometry_id, 0.0}}}).status().code(), absl::StatusCode::kAlreadyExists);
  EXPECT_TRUE(h.search().hypotheses().empty());
  EXPECT_EQ(h.search().stats().levels, 0);
  EXPECT_EQ(h.optimizer().num_constraints(), constraints_before);

  // The valid hypothesis' id was not kept: it can be proposed again, and a malformed group after
  // a good one in the same call leaves the good one decided.
  r = h.search().Decide({{Hypothesis{valid, 0.0}}, {Hypothesis{unknown_node, 0.0}}});
  EXPECT_EQ(r.status().code(), absl::StatusCode::kNotFound);
  ASSERT_EQ(h.search().hypotheses().size(), 1u);
  EXPECT_EQ(StatusOf(h.search(), valid.id.value), ConstraintStatus::kActive) << Describe(h.search());
  EXPECT_EQ(h.search().stats().levels, 1);
  EXPECT_EQ(h.optimizer().num_constraints(), constraints_before + 1);
  // And the search goes on normally.
  h.AddUpTo(40);
  const Constraint next = TrueClosure(t, kFirstClosureId + 2, 5, 40, rng);
  ASSERT_TRUE(h.search().Decide({{Hypothesis{next, 0.0}}}).ok());
  EXPECT_EQ(StatusOf(h.search(), next.id.value), ConstraintStatus::kActive) << Describe(h.search());
}

// The search owns every fixed constraint (a map builder keeps no copy): a node's sequential
// constraint added with it acts, one kept without acting is only listed, and a removed one stops
// acting but stays listed as rejected. Hypotheses are not fixed constraints.
TEST(DataAssociationTest, FixedConstraintsAreListedWithTheirStatus) {
  const Trajectory t = SquareTrajectory();
  CeresOptimizer optimizer;
  DataAssociation search(&optimizer, PureSearch());
  search.AddNode(Node(0), Pose2());
  const Constraint odometry = MakeConstraint(OdometryId(1), 0, 1, t.odometry[1], t.information[1],
                                             ConstraintType::kSequential);
  ASSERT_TRUE(search.AddNode(Node(1), t.odometry[1], odometry).ok());
  EXPECT_EQ(optimizer.num_constraints(), 1);
  Constraint kept = MakeConstraint(1000, 0, 1, t.odometry[1], t.information[1],
                                   ConstraintType::kPrior);
  kept.status = ConstraintStatus::kRejected;
  search.KeepConstraint(kept);
  EXPECT_EQ(optimizer.num_constraints(), 1);
  ASSERT_EQ(search.fixed_constraints().size(), 2u);
  EXPECT_EQ(search.fixed_constraints().at(odometry.id).status, ConstraintStatus::kActive);
  EXPECT_EQ(search.fixed_constraints().at(kept.id).status, ConstraintStatus::kRejected);
  // A node whose sequential constraint does not fit is added, the constraint is not.
  Constraint bad = MakeConstraint(OdometryId(2), 1, 1, t.odometry[2], t.information[2],
                                  ConstraintType::kSequential);
  EXPECT_EQ(search.AddNode(Node(2), t.odometry[2], bad).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(search.fixed_constraints().count(bad.id), 0u);

  ASSERT_TRUE(search.RemoveFixedConstraint(odometry.id).ok());
  EXPECT_EQ(optimizer.num_constraints(), 0);
  EXPECT_EQ(search.fixed_constraints().at(odometry.id).status, ConstraintStatus::kRejected);
  EXPECT_EQ(search.RemoveFixedConstraint(core::ConstraintId{999}).code(),
            absl::StatusCode::kNotFound);
  EXPECT_TRUE(search.hypotheses().empty());
}

// A node the optimizer holds fixed (a g2o FIX vertex; OptimizeGraphLazy sets them) stays where it
// is. The upper bound's local window optimisation moves every window node, including a loop
// closure's older endpoint, and an accept decided by that bound writes the refined poses back.
TEST(DataAssociationTest, UpperBoundAcceptDoesNotMoveAFixedNode) {
  const Trajectory t = SquareTrajectory();
  Harness h(t);
  h.AddUpTo(0);
  ASSERT_TRUE(h.optimizer().SetFixed(Node(0), true).ok());
  RunClosures(h, SquareTrueClosures(t), kSquareNodes);
  ASSERT_GE(h.search().stats().accepted_by_upper_bound, 1) << Describe(h.search());
  const Pose2 p = *h.optimizer().Pose(Node(0));
  EXPECT_EQ(p.x(), 0.0);
  EXPECT_EQ(p.y(), 0.0);
  EXPECT_EQ(p.theta(), 0.0);
}

// Local solves (the graph worker's backlog mode) prove accepts over a window and otherwise leave
// the decision to the exact evaluation. The first closure of the square comes with a rival
// alignment 5 cm off (log-likelihood -2.5), so no bound decides its level (the true one's bound
// over the newest 24 nodes, 3.23, is above the rival's lower bound, 3.16): with a window of the
// whole loop the local solve accepts the true alignment itself, with a window too small for the
// loop's correction it falls back; either way every true closure is accepted, the rival and
// every false closure rejected, and the settled optimum is the plain one.
TEST(DataAssociationTest, LocalSolvesDecideAsTheExactEvaluationsDo) {
  const Trajectory t = SquareTrajectory();
  const std::vector<Constraint> good = SquareTrueClosures(t);
  const std::vector<Constraint> bad = SquareFalseClosures(t, 12);
  Constraint rival = good.front();
  rival.id = core::ConstraintId{kFirstClosureId + 5000};
  rival.from_to = Pose2(rival.from_to.x() + 0.05, rival.from_to.y(), rival.from_to.theta());
  std::map<int, std::vector<std::vector<Hypothesis>>> by_newer;
  for (const Constraint& c : good) {
    std::vector<Hypothesis> group = {Hypothesis{c, 0.0}};
    if (c.id == good.front().id) group.push_back(Hypothesis{rival, -2.5});
    by_newer[static_cast<int>(c.to.index)].push_back(group);
  }
  for (const Constraint& c : bad) by_newer[static_cast<int>(c.to.index)].push_back({Hypothesis{c, 0.0}});
  const Plain plain = PlainOptimum(t, kSquareNodes, good);
  for (int window : {kSquareNodes, 6}) {
    SCOPED_TRACE(window);
    Harness h(t, PureSearch());
    h.search().set_local_solve_nodes(window);
    for (int k = 0; k < kSquareNodes; ++k) {
      h.AddUpTo(k);
      const auto it = by_newer.find(k);
      if (it == by_newer.end()) continue;
      ASSERT_TRUE(h.search().Decide(it->second).ok());
    }
    for (const Constraint& c : good) {
      EXPECT_EQ(StatusOf(h.search(), c.id.value), ConstraintStatus::kActive)
          << "true closure h" << c.id.value << "\n" << Describe(h.search());
    }
    EXPECT_EQ(StatusOf(h.search(), rival.id.value), ConstraintStatus::kRejected) << Describe(h.search());
    for (const Constraint& c : bad) {
      EXPECT_EQ(StatusOf(h.search(), c.id.value), ConstraintStatus::kRejected)
          << "false closure h" << c.id.value << "\n" << Describe(h.search());
    }
    const AssociationStats& s = h.search().stats();
    EXPECT_GT(s.local_solves, 0) << Describe(h.search());
    if (window == kSquareNodes) {
      EXPECT_GT(s.accepted_by_local_solve, 0) << Describe(h.search());
    }
    ASSERT_TRUE(h.search().Settle(100).ok());
    EXPECT_NEAR(h.optimizer().Chi2(), plain.chi2, 1e-3 * plain.chi2);
    EXPECT_LT(MaxPositionDifference(h.optimizer().Poses(), plain.poses), 0.01);
  }
}

}  // namespace
}  // namespace adit::backend
