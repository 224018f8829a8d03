#include "server/robot_service.h"

#include <chrono>
#include <memory>
#include <optional>

#include "absl/strings/str_cat.h"
#include "server/graph_worker.h"
#include "server/grpc_util.h"
#include "server/submap_store.h"

namespace adit::server {
namespace {

void SetCode(adit::v1::UploadSubmapsResponse* r, absl::StatusCode code, const std::string& msg) {
  r->set_code(static_cast<int>(ToGrpcCode(code)));
  r->set_message(msg);
}

}  // namespace

RobotServiceImpl::RobotServiceImpl(SubmapStore* store, GraphWorker* worker,
                                   const Authenticator* authenticator,
                                   const proto_convert::SubmapLimits& limits)
    : store_(store), worker_(worker), authenticator_(authenticator), limits_(limits) {}

grpc::Status RobotServiceImpl::RegisterRobot(grpc::ServerContext* context,
                                             const adit::v1::RegisterRobotRequest* request,
                                             adit::v1::RegisterRobotResponse* response) {
  auto principal = AuthenticateCall(*authenticator_, *context);
  if (!principal.ok()) return ToGrpc(principal.status());
  if (auto s = proto_convert::ValidateRobotName(request->robot(), "robot",
                                                limits_.max_robot_name_length);
      !s.ok()) {
    return ToGrpc(s);
  }
  if (auto s = CanWriteRobot(*principal, request->robot()); !s.ok()) return ToGrpc(s);
  auto id = store_->GetOrCreateRobot(request->robot());
  if (!id.ok()) return ToGrpc(absl::UnavailableError(absl::StrCat("storage: ", id.status().message())));
  response->set_robot(request->robot());
  response->set_robot_id(*id);
  response->set_next_submap_index(store_->NextIndex(*id));
  return grpc::Status::OK;
}

grpc::Status RobotServiceImpl::FinishTrajectory(grpc::ServerContext* context,
                                                const adit::v1::FinishTrajectoryRequest* request,
                                                adit::v1::FinishTrajectoryResponse* response) {
  auto principal = AuthenticateCall(*authenticator_, *context);
  if (!principal.ok()) return ToGrpc(principal.status());
  if (auto s = proto_convert::ValidateRobotName(request->robot(), "robot",
                                                limits_.max_robot_name_length);
      !s.ok()) {
    return ToGrpc(s);
  }
  if (auto s = CanWriteRobot(*principal, request->robot()); !s.ok()) return ToGrpc(s);
  const std::optional<int32_t> id = store_->FindRobot(request->robot());
  if (!id) return ToGrpc(absl::NotFoundError(absl::StrCat("robot: unknown robot '", request->robot(), "'")));
  // Every acknowledged submap was queued before its ack, so the optimisation queued now runs
  // after all of them.
  const auto t0 = std::chrono::steady_clock::now();
  if (absl::Status s = worker_->OptimizeAfterQueued(); !s.ok()) return ToGrpc(s);
  const double optimize_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const auto snapshot = worker_->snapshot();
  int64_t submaps = 0;
  for (auto it = snapshot->submaps.lower_bound(core::SubmapId{*id, 0});
       it != snapshot->submaps.end() && it->first.robot == *id; ++it) {
    ++submaps;
  }
  response->set_robot(request->robot());
  response->set_submaps(submaps);
  response->set_version(snapshot->version);
  response->set_final_chi2(snapshot->stats.final_chi2);
  response->set_optimize_s(optimize_s);
  return grpc::Status::OK;
}

adit::v1::UploadSubmapsResponse RobotServiceImpl::HandleUpload(
    const Principal& principal, const adit::v1::UploadSubmapsRequest& request) {
  adit::v1::UploadSubmapsResponse response;
  const adit::v1::Submap& in = request.submap();
  response.set_robot(in.robot());
  response.set_index(in.index());
  if (!request.has_submap()) {
    SetCode(&response, absl::StatusCode::kInvalidArgument, "submap: missing");
    return response;
  }
  // 1. Validate and convert.
  absl::StatusOr<core::Submap> submap = proto_convert::FromProto(in, limits_);
  if (!submap.ok()) {
    SetCode(&response, submap.status().code(), std::string(submap.status().message()));
    return response;
  }
  // 2. Authorise.
  if (auto s = CanWriteRobot(principal, in.robot()); !s.ok()) {
    SetCode(&response, s.code(), std::string(s.message()));
    return response;
  }
  // 3-4. Deduplicate, check the index, store, queue: atomically with respect to other streams.
  const std::string bytes = in.SerializeAsString();
  std::lock_guard lock(upload_mutex_);
  std::optional<int32_t> robot_id = store_->FindRobot(in.robot());
  if (!robot_id) {
    if (in.index() != 0) {
      SetCode(&response, absl::StatusCode::kFailedPrecondition,
              absl::StrCat("submap.index: expected 0 (robot '", in.robot(), "' has no submaps)"));
      return response;
    }
    absl::StatusOr<int32_t> created = store_->GetOrCreateRobot(in.robot());
    if (!created.ok()) {
      SetCode(&response, absl::StatusCode::kUnavailable,
              absl::StrCat("storage: ", created.status().message()));
      return response;
    }
    robot_id = *created;
  }
  absl::StatusOr<PutResult> put = store_->PutSubmap(*robot_id, in.index(), bytes);
  if (!put.ok()) {
    SetCode(&response, absl::StatusCode::kUnavailable,
            absl::StrCat("storage: ", put.status().message()));
    return response;
  }
  switch (put->outcome) {
    case PutOutcome::kStored: {
      submap->id.robot = *robot_id;
      worker_->Enqueue(std::make_shared<const core::Submap>(std::move(*submap)));
      SetCode(&response, absl::StatusCode::kOk, "");
      break;
    }
    case PutOutcome::kDuplicate:
      SetCode(&response, absl::StatusCode::kOk, "");
      response.set_duplicate(true);
      break;
    case PutOutcome::kConflict:
      SetCode(&response, absl::StatusCode::kAlreadyExists,
              absl::StrCat("submap.index: submap ", in.index(), " of robot '", in.robot(),
                           "' is already stored with different content"));
      break;
    case PutOutcome::kOutOfOrder:
      SetCode(&response, absl::StatusCode::kFailedPrecondition,
              absl::StrCat("submap.index: expected ", put->next_index, ", got ", in.index()));
      break;
  }
  return response;
}

grpc::Status RobotServiceImpl::UploadSubmaps(
    grpc::ServerContext* context,
    grpc::ServerReaderWriter<adit::v1::UploadSubmapsResponse, adit::v1::UploadSubmapsRequest>*
        stream) {
  auto principal = AuthenticateCall(*authenticator_, *context);
  if (!principal.ok()) return ToGrpc(principal.status());
  if (auto s = CanWriteAny(*principal); !s.ok()) return ToGrpc(s);
  adit::v1::UploadSubmapsRequest request;
  while (stream->Read(&request)) {
    const adit::v1::UploadSubmapsResponse response = HandleUpload(*principal, request);
    if (!stream->Write(response)) break;  // the client went away; what is stored stays stored
  }
  return grpc::Status::OK;
}

}  // namespace adit::server
