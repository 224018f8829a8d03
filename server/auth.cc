#include "server/auth.h"

#include <fstream>
#include <set>
#include <sstream>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "proto/convert.h"

namespace adit::server {
namespace {

// Constant-time comparison (no early exit on the first differing byte).
bool SameToken(const std::string& a, const std::string& b) {
  unsigned char diff = a.size() == b.size() ? 0 : 1;
  const size_t n = std::min(a.size(), b.size());
  for (size_t i = 0; i < n; ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

}  // namespace

const char* ToString(Role role) {
  switch (role) {
    case Role::kRobot: return "robot";
    case Role::kOperator: return "operator";
    case Role::kAdmin: return "admin";
  }
  return "?";
}

absl::StatusOr<std::vector<TokenEntry>> ParseTokens(const std::string& text,
                                                    const std::string& source) {
  std::vector<TokenEntry> out;
  std::set<std::string> seen;
  std::istringstream in(text);
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    const std::string where = absl::StrCat(source, ":", line_no, ": ");
    if (const size_t hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    std::vector<std::string> words =
        absl::StrSplit(line, absl::ByAnyChar(" \t\r"), absl::SkipEmpty());
    if (words.empty()) continue;
    if (words.size() < 2 || words.size() > 3) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, "expected `TOKEN ROLE [ROBOT]`, got ", words.size(), " fields"));
    }
    TokenEntry e;
    e.token = words[0];
    const std::string& role = words[1];
    if (role == "robot") {
      e.principal.role = Role::kRobot;
      if (words.size() != 3) {
        return absl::InvalidArgumentError(
            absl::StrCat(where, "role robot needs the robot name: `TOKEN robot ROBOT`"));
      }
      e.principal.robot = words[2];
      if (absl::Status s = proto_convert::ValidateRobotName(words[2], "robot"); !s.ok()) {
        return absl::InvalidArgumentError(absl::StrCat(where, s.message()));
      }
    } else if (role == "operator" || role == "admin") {
      e.principal.role = role == "operator" ? Role::kOperator : Role::kAdmin;
      if (words.size() != 2) {
        return absl::InvalidArgumentError(
            absl::StrCat(where, "role ", role, " takes no robot name"));
      }
    } else {
      return absl::InvalidArgumentError(
          absl::StrCat(where, "unknown role '", role, "' (robot, operator or admin)"));
    }
    if (!seen.insert(e.token).second) {
      return absl::InvalidArgumentError(absl::StrCat(where, "duplicate token"));
    }
    out.push_back(std::move(e));
  }
  return out;
}

absl::StatusOr<std::vector<TokenEntry>> LoadTokensFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot read tokens file"));
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return absl::DataLossError(absl::StrCat(path, ": error reading tokens file"));
  return ParseTokens(text.str(), path);
}

bool IsLoopbackPeer(const std::string& peer) {
  if (absl::StartsWith(peer, "unix:")) return true;
  if (absl::StartsWith(peer, "ipv4:127.")) return true;
  if (absl::StartsWith(peer, "ipv6:[::1]")) return true;
  if (absl::StartsWith(peer, "ipv6:[::ffff:127.")) return true;
  return false;
}

Authenticator::Authenticator(std::optional<std::vector<TokenEntry>> tokens)
    : tokens_(std::move(tokens)) {}

absl::StatusOr<Principal> Authenticator::Authenticate(
    const std::optional<std::string>& authorization, const std::string& peer) const {
  if (!tokens_) {
    if (!IsLoopbackPeer(peer)) {
      return absl::PermissionDeniedError(absl::StrCat(
          "this server has no tokens file and accepts loopback clients only (peer ", peer, ")"));
    }
    Principal p;
    p.role = Role::kAdmin;
    p.loopback_only_mode = true;
    return p;
  }
  if (!authorization) {
    return absl::UnauthenticatedError("missing `authorization: Bearer TOKEN` metadata");
  }
  constexpr std::string_view kBearer = "Bearer ";
  std::string value = *authorization;
  if (value.size() <= kBearer.size() ||
      !absl::EqualsIgnoreCase(value.substr(0, kBearer.size()), std::string(kBearer))) {
    return absl::UnauthenticatedError("authorization metadata must be `Bearer TOKEN`");
  }
  const std::string token(absl::StripAsciiWhitespace(value.substr(kBearer.size())));
  const TokenEntry* match = nullptr;
  for (const TokenEntry& e : *tokens_) {
    if (SameToken(e.token, token)) match = &e;  // no early exit
  }
  if (!match) return absl::UnauthenticatedError("unknown token");
  return match->principal;
}

absl::Status CanRead(const Principal& principal) {
  return absl::OkStatus();  // every role reads
}

absl::Status CanWriteAny(const Principal& principal) {
  if (principal.role == Role::kOperator) {
    return absl::PermissionDeniedError("role operator is read-only");
  }
  return absl::OkStatus();
}

absl::Status CanWriteRobot(const Principal& principal, const std::string& robot) {
  switch (principal.role) {
    case Role::kAdmin: return absl::OkStatus();
    case Role::kOperator: return absl::PermissionDeniedError("role operator is read-only");
    case Role::kRobot:
      if (principal.robot == robot) return absl::OkStatus();
      return absl::PermissionDeniedError(absl::StrCat("token of robot '", principal.robot,
                                                      "' may not write robot '", robot, "'"));
  }
  return absl::PermissionDeniedError("unknown role");
}

}  // namespace adit::server
