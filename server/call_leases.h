// Leases of the read budget held until their gRPC call has ended, i.e. until its answer has been
// sent: the sync API serialises and sends a unary answer after the handler returns, so a lease
// that ends with the handler would leave the answer's messages and bytes uncounted. A handler
// Hold()s its lease under its ServerContext; the server interceptor that CallLeases::Factory()
// makes (one per call, destroyed with the call) returns it.
// Thread-safety: thread-safe (the map is guarded by mutex_, checked by clang's -Wthread-safety).
#pragma once

#include <map>
#include <memory>
#include <vector>

#include <grpcpp/support/server_interceptor.h>

#include "absl/synchronization/mutex.h"
#include "server/memory_budget.h"

namespace adit::server {

class CallLeases {
 public:
  // Without the factory's interceptor installed (enabled() false) the lease ends here instead.
  void Hold(const grpc::ServerContextBase* call, MemoryBudget::Lease lease)
      ABSL_LOCKS_EXCLUDED(mutex_);
  void End(const grpc::ServerContextBase* call) ABSL_LOCKS_EXCLUDED(mutex_);
  // For grpc::ServerBuilder::experimental().SetInterceptorCreators; enables Hold().
  std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface> Factory();
  int held() const ABSL_LOCKS_EXCLUDED(mutex_);  // calls holding leases (tests)

 private:
  mutable absl::Mutex mutex_;
  bool enabled_ ABSL_GUARDED_BY(mutex_) = false;
  std::map<const grpc::ServerContextBase*, std::vector<MemoryBudget::Lease>> leases_
      ABSL_GUARDED_BY(mutex_);
};

}  // namespace adit::server
