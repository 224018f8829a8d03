#include "server/health_probe.h"

#include <chrono>
#include <fstream>
#include <sstream>

#include <grpcpp/create_channel.h>
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/security/credentials.h>
#include <grpcpp/support/byte_buffer.h>
#include <grpcpp/support/channel_arguments.h>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "server/grpc_util.h"

namespace adit::server {
namespace {

// HealthCheckRequest { string service = 1; }
std::string EncodeRequest(const std::string& service) {
  if (service.empty()) return {};
  std::string out;
  out.push_back(char(0x0a));  // field 1, length-delimited
  size_t n = service.size();
  while (n >= 0x80) {
    out.push_back(char((n & 0x7f) | 0x80));
    n >>= 7;
  }
  out.push_back(char(n));
  return out + service;
}

// HealthCheckResponse { ServingStatus status = 1; }: SERVING = 1. Returns -1 when malformed.
int DecodeStatus(const std::string& bytes) {
  int status = 0;  // proto3 default: UNKNOWN
  size_t i = 0;
  while (i < bytes.size()) {
    const uint8_t tag = uint8_t(bytes[i++]);
    const int wire = tag & 7;
    if (wire == 0) {
      uint64_t v = 0;
      int shift = 0;
      while (i < bytes.size()) {
        const uint8_t b = uint8_t(bytes[i++]);
        v |= uint64_t(b & 0x7f) << shift;
        shift += 7;
        if (!(b & 0x80)) break;
      }
      if ((tag >> 3) == 1) status = int(v);
    } else if (wire == 2) {
      uint64_t len = 0;
      int shift = 0;
      while (i < bytes.size()) {
        const uint8_t b = uint8_t(bytes[i++]);
        len |= uint64_t(b & 0x7f) << shift;
        shift += 7;
        if (!(b & 0x80)) break;
      }
      i += len;
    } else {
      return -1;
    }
  }
  return status;
}

}  // namespace

absl::Status ProbeHealth(const HealthProbeOptions& options) {
  std::shared_ptr<grpc::ChannelCredentials> credentials;
  grpc::ChannelArguments args;
  if (!options.tls_ca_file.empty()) {
    std::ifstream in(options.tls_ca_file, std::ios::binary);
    if (!in) return absl::NotFoundError(absl::StrCat(options.tls_ca_file, ": cannot read"));
    std::ostringstream pem;
    pem << in.rdbuf();
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = pem.str();
    credentials = grpc::SslCredentials(ssl);
    if (!options.tls_target_name.empty()) {
      args.SetSslTargetNameOverride(options.tls_target_name);
    }
  } else {
    credentials = grpc::InsecureChannelCredentials();
  }
  auto channel = grpc::CreateCustomChannel(options.address, credentials, args);
  grpc::GenericStub stub(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::milliseconds(int64_t(options.timeout_s * 1000)));
  const std::string request_bytes = EncodeRequest(options.service);
  grpc::Slice slice(request_bytes);
  grpc::ByteBuffer request(&slice, 1);
  grpc::ByteBuffer response;

  // The call's end, from gRPC's callback thread.
  struct Reply {
    absl::Mutex mutex;
    absl::CondVar done_cv;
    bool done ABSL_GUARDED_BY(mutex) = false;
    grpc::Status status ABSL_GUARDED_BY(mutex);
  } reply;
  stub.UnaryCall(&context, "/grpc.health.v1.Health/Check", grpc::StubOptions(), &request,
                 &response, [&reply](grpc::Status s) {
                   absl::MutexLock lock(&reply.mutex);
                   reply.status = std::move(s);
                   reply.done = true;
                   reply.done_cv.Signal();
                 });
  grpc::Status status;
  {
    absl::MutexLock lock(&reply.mutex);
    while (!reply.done) reply.done_cv.Wait(&reply.mutex);
    status = std::move(reply.status);
  }
  if (!status.ok()) {
    return absl::Status(static_cast<absl::StatusCode>(status.error_code()),
                        absl::StrCat("health check of ", options.address, ": ",
                                     status.error_message()));
  }
  std::vector<grpc::Slice> slices;
  if (!response.Dump(&slices).ok()) return absl::InternalError("health check: bad response");
  std::string bytes;
  for (const grpc::Slice& s : slices) bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
  const int serving = DecodeStatus(bytes);
  if (serving != 1) {
    return absl::UnavailableError(
        absl::StrCat("health check of ", options.address, ": not serving (status ", serving, ")"));
  }
  return absl::OkStatus();
}

}  // namespace adit::server
