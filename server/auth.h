// Authentication and authorisation of the server's RPCs (docs/design.md "The command-line contract").
// Clients send "authorization: Bearer TOKEN" in the request metadata. The tokens file has one
// token per line, `TOKEN ROLE [ROBOT]`, ROLE one of
//   robot     writes only ROBOT (register, upload) and reads everything,
//   operator  reads only,
//   admin     reads and writes everything;
// `#` starts a comment, blank lines are ignored, a malformed line is an error naming file:line.
// Missing or unknown token: UNAUTHENTICATED; wrong role or robot: PERMISSION_DENIED.
// Without a tokens file the server accepts loopback clients only (as admin) and refuses every
// other peer with PERMISSION_DENIED.
// Thread-safety: immutable after construction; use from any thread.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace adit::server {

enum class Role { kRobot, kOperator, kAdmin };
const char* ToString(Role role);

struct Principal {
  Role role = Role::kOperator;
  std::string robot;  // for kRobot: the only robot it may write
  bool loopback_only_mode = false;  // true: accepted because the peer is local, no token used
};

struct TokenEntry {
  std::string token;
  Principal principal;
};

// Parses tokens-file text; `source` names the file in errors ("tokens.txt:3: ...").
absl::StatusOr<std::vector<TokenEntry>> ParseTokens(const std::string& text,
                                                    const std::string& source);
absl::StatusOr<std::vector<TokenEntry>> LoadTokensFile(const std::string& path);

// True for gRPC peer strings of the local host: "ipv4:127.x.x.x:port", "ipv6:[::1]:port",
// "ipv6:[::ffff:127.x.x.x]:port", "unix:...".
bool IsLoopbackPeer(const std::string& peer);

class Authenticator {
 public:
  // nullopt: no tokens file (loopback clients only).
  explicit Authenticator(std::optional<std::vector<TokenEntry>> tokens);

  bool has_tokens() const { return tokens_.has_value(); }

  // `authorization` is the value of the "authorization" metadata (nullopt when absent),
  // `peer` the gRPC peer string.
  absl::StatusOr<Principal> Authenticate(const std::optional<std::string>& authorization,
                                         const std::string& peer) const;

 private:
  std::optional<std::vector<TokenEntry>> tokens_;
};

// Authorisation decisions (PERMISSION_DENIED naming the rule on refusal).
absl::Status CanRead(const Principal& principal);
absl::Status CanWriteRobot(const Principal& principal, const std::string& robot);
// May write some robot at all (opening an upload stream): robot and admin roles.
absl::Status CanWriteAny(const Principal& principal);

}  // namespace adit::server
