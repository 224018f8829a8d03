// Small helpers shared by the gRPC handlers: absl::Status -> grpc::Status, the error naming a
// request's field, and authenticating a call from its metadata ("authorization: Bearer TOKEN")
// and peer address.
// Thread-safety: pure functions.
#pragma once

#include <grpcpp/server_context.h>
#include <grpcpp/support/status.h>

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "server/auth.h"

namespace adit::server {

grpc::StatusCode ToGrpcCode(absl::StatusCode code);
grpc::Status ToGrpc(const absl::Status& status);

// INVALID_ARGUMENT "field: what".
absl::Status Invalid(const std::string& field, const std::string& what);

absl::StatusOr<Principal> AuthenticateCall(const Authenticator& authenticator,
                                           const grpc::ServerContext& context);
// AuthenticateCall for a call about `robot`: a robot token for another robot is
// PERMISSION_DENIED "robot: a robot token may <action> only for its own robot 'NAME'".
absl::StatusOr<Principal> AuthenticateForRobot(const Authenticator& authenticator,
                                               const grpc::ServerContext& context,
                                               const std::string& robot, const char* action);

}  // namespace adit::server
