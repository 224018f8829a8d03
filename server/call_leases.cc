#include "server/call_leases.h"

#include <utility>

namespace adit::server {
namespace {

// Returns the call's leases when the call ends (gRPC destroys a call's interceptors with it).
class EndOfCall final : public grpc::experimental::Interceptor {
 public:
  EndOfCall(const grpc::ServerContextBase* call, CallLeases* leases)
      : call_(call), leases_(leases) {}
  ~EndOfCall() override { leases_->End(call_); }
  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    methods->Proceed();
  }

 private:
  const grpc::ServerContextBase* call_;
  CallLeases* leases_;
};

class EndOfCallFactory final : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  explicit EndOfCallFactory(CallLeases* leases) : leases_(leases) {}
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override {
    return new EndOfCall(info->server_context(), leases_);
  }

 private:
  CallLeases* leases_;
};

}  // namespace

void CallLeases::Hold(const grpc::ServerContextBase* call, MemoryBudget::Lease lease) {
  std::vector<MemoryBudget::Lease> dropped;  // returned after the lock
  absl::MutexLock lock(&mutex_);
  if (!enabled_) {
    dropped.push_back(std::move(lease));
    return;
  }
  leases_[call].push_back(std::move(lease));
}

void CallLeases::End(const grpc::ServerContextBase* call) {
  std::vector<MemoryBudget::Lease> ended;  // returned after the lock
  absl::MutexLock lock(&mutex_);
  const auto it = leases_.find(call);
  if (it == leases_.end()) return;
  ended = std::move(it->second);
  leases_.erase(it);
}

std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface> CallLeases::Factory() {
  absl::MutexLock lock(&mutex_);
  enabled_ = true;
  return std::make_unique<EndOfCallFactory>(this);
}

int CallLeases::held() const {
  absl::MutexLock lock(&mutex_);
  return int(leases_.size());
}

}  // namespace adit::server
