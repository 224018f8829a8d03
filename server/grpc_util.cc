#include "server/grpc_util.h"

#include <string>

#include "absl/strings/str_cat.h"

namespace adit::server {

grpc::StatusCode ToGrpcCode(absl::StatusCode code) {
  // absl and gRPC share the canonical code numbers 0..16.
  return static_cast<grpc::StatusCode>(static_cast<int>(code));
}

grpc::Status ToGrpc(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  return grpc::Status(ToGrpcCode(status.code()), std::string(status.message()));
}

absl::Status Invalid(const std::string& field, const std::string& what) {
  return absl::InvalidArgumentError(absl::StrCat(field, ": ", what));
}

absl::StatusOr<Principal> AuthenticateCall(const Authenticator& authenticator,
                                           const grpc::ServerContext& context) {
  std::optional<std::string> authorization;
  const auto& metadata = context.client_metadata();
  if (auto it = metadata.find("authorization"); it != metadata.end()) {
    authorization = std::string(it->second.data(), it->second.size());
  }
  return authenticator.Authenticate(authorization, context.peer());
}

absl::StatusOr<Principal> AuthenticateForRobot(const Authenticator& authenticator,
                                               const grpc::ServerContext& context,
                                               const std::string& robot, const char* action) {
  absl::StatusOr<Principal> principal = AuthenticateCall(authenticator, context);
  if (principal.ok() && principal->role == Role::kRobot && principal->robot != robot) {
    return absl::PermissionDeniedError(absl::StrCat("robot: a robot token may ", action,
                                                    " only for its own robot '",
                                                    principal->robot, "'"));
  }
  return principal;
}

}  // namespace adit::server
