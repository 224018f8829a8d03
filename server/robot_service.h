// adit.v1.RobotService: robots register and stream submaps. Thin handlers: authenticate,
// validate and convert at the edge (proto/convert.h), store durably (SubmapStore), then hand the
// submap to the graph worker. Per submap of an upload stream, in this order:
//   1. validate: refusal INVALID_ARGUMENT naming the field, nothing stored, stream continues;
//   2. authorise the robot: PERMISSION_DENIED;
//   3. (robot, index) already stored: same bytes -> OK with duplicate = true, other bytes ->
//      ALREADY_EXISTS; index != the robot's next index -> FAILED_PRECONDITION
//      "submap.index: expected N";
//   4. commit to the store, queue to the graph worker, acknowledge OK.
// Thread-safety: gRPC calls handlers from many threads; the store is thread-safe and one mutex
// makes "store + enqueue" atomic, so the worker receives each robot's submaps in index order.
#pragma once

#include <mutex>

#include "adit/v1/robot_service.grpc.pb.h"
#include "proto/convert.h"
#include "server/auth.h"

namespace adit::server {

class GraphWorker;
class SubmapStore;

class RobotServiceImpl final : public adit::v1::RobotService::Service {
 public:
  RobotServiceImpl(SubmapStore* store, GraphWorker* worker, const Authenticator* authenticator,
                   const proto_convert::SubmapLimits& limits);

  grpc::Status RegisterRobot(grpc::ServerContext* context,
                             const adit::v1::RegisterRobotRequest* request,
                             adit::v1::RegisterRobotResponse* response) override;
  grpc::Status UploadSubmaps(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<adit::v1::UploadSubmapsResponse, adit::v1::UploadSubmapsRequest>*
          stream) override;

  grpc::Status FinishTrajectory(grpc::ServerContext* context,
                                const adit::v1::FinishTrajectoryRequest* request,
                                adit::v1::FinishTrajectoryResponse* response) override;

  // One upload request -> its response (exposed for tests of the decision logic).
  adit::v1::UploadSubmapsResponse HandleUpload(const Principal& principal,
                                               const adit::v1::UploadSubmapsRequest& request);

 private:
  SubmapStore* store_;
  GraphWorker* worker_;
  const Authenticator* authenticator_;
  proto_convert::SubmapLimits limits_;
  std::mutex upload_mutex_;
};

}  // namespace adit::server
