#include "server/auth.h"

#include <fstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/server/test_util.h"

namespace adit::server {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

TEST(TokensFileTest, ParsesRolesCommentsAndBlankLines) {
  auto tokens = ParseTokens(
      "# adit tokens\n"
      "\n"
      "t-alpha robot alpha   # the first robot\n"
      "\tt-op operator\n"
      "t-admin admin\r\n",
      "tokens.txt");
  ASSERT_TRUE(tokens.ok()) << tokens.status();
  ASSERT_EQ(tokens->size(), 3u);
  EXPECT_EQ((*tokens)[0].token, "t-alpha");
  EXPECT_EQ((*tokens)[0].principal.role, Role::kRobot);
  EXPECT_EQ((*tokens)[0].principal.robot, "alpha");
  EXPECT_EQ((*tokens)[1].principal.role, Role::kOperator);
  EXPECT_EQ((*tokens)[2].principal.role, Role::kAdmin);
}

TEST(TokensFileTest, MalformedLinesNameFileAndLine) {
  const std::pair<const char*, const char*> cases[] = {
      {"ok admin\njustatoken\n", "tokens.txt:2: "},
      {"a robot\n", "tokens.txt:1: "},                 // robot without name
      {"a operator alpha\n", "tokens.txt:1: "},        // operator with a robot
      {"\n\na superuser\n", "tokens.txt:3: "},         // unknown role
      {"a admin\na operator\n", "tokens.txt:2: "},     // duplicate token
      {"a robot bad/name\n", "tokens.txt:1: "},        // invalid robot name
      {"a robot alpha extra\n", "tokens.txt:1: "},     // too many fields
  };
  for (const auto& [text, prefix] : cases) {
    auto tokens = ParseTokens(text, "tokens.txt");
    ASSERT_FALSE(tokens.ok()) << text;
    EXPECT_EQ(tokens.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(tokens.status().message()), StartsWith(prefix)) << text;
  }
}

TEST(TokensFileTest, LoadsFileAndReportsMissingFile) {
  testing::TempDir dir;
  { std::ofstream(dir.file("tokens")) << "k admin\nbad\n"; }
  auto bad = LoadTokensFile(dir.file("tokens"));
  ASSERT_FALSE(bad.ok());
  EXPECT_THAT(std::string(bad.status().message()), StartsWith(dir.file("tokens") + ":2: "));
  auto missing = LoadTokensFile(dir.file("nope"));
  ASSERT_FALSE(missing.ok());
  EXPECT_THAT(std::string(missing.status().message()), HasSubstr(dir.file("nope")));
}

TEST(AuthenticatorTest, RecognisesLoopbackPeers) {
  EXPECT_TRUE(IsLoopbackPeer("ipv4:127.0.0.1:5000"));
  EXPECT_TRUE(IsLoopbackPeer("ipv4:127.1.2.3:5000"));
  EXPECT_TRUE(IsLoopbackPeer("ipv6:[::1]:5000"));
  EXPECT_TRUE(IsLoopbackPeer("ipv6:[::ffff:127.0.0.1]:5000"));
  EXPECT_TRUE(IsLoopbackPeer("unix:/tmp/sock"));
  EXPECT_FALSE(IsLoopbackPeer("ipv4:10.0.0.7:5000"));
  EXPECT_FALSE(IsLoopbackPeer("ipv4:128.0.0.1:5000"));
  EXPECT_FALSE(IsLoopbackPeer("ipv6:[2001:db8::1]:5000"));
  EXPECT_FALSE(IsLoopbackPeer("ipv6:[::ffff:10.0.0.1]:5000"));
}

TEST(AuthenticatorTest, WithoutTokensAcceptsOnlyLoopbackPeers) {
  Authenticator auth(std::nullopt);
  auto local = auth.Authenticate(std::nullopt, "ipv4:127.0.0.1:4000");
  ASSERT_TRUE(local.ok());
  EXPECT_EQ(local->role, Role::kAdmin);
  EXPECT_TRUE(local->loopback_only_mode);
  auto remote = auth.Authenticate(std::string("Bearer whatever"), "ipv4:192.168.1.5:4000");
  ASSERT_FALSE(remote.ok());
  EXPECT_EQ(remote.status().code(), absl::StatusCode::kPermissionDenied);
  EXPECT_THAT(std::string(remote.status().message()), HasSubstr("loopback"));
}

TEST(AuthenticatorTest, WithTokensNeedsAKnownBearerToken) {
  Authenticator auth(*ParseTokens("secret-1 robot alpha\nsecret-2 operator\n", "t"));
  const std::string peer = "ipv4:10.1.1.1:1";
  auto ok = auth.Authenticate(std::string("Bearer secret-1"), peer);
  ASSERT_TRUE(ok.ok());
  EXPECT_EQ(ok->role, Role::kRobot);
  EXPECT_EQ(ok->robot, "alpha");
  EXPECT_EQ(auth.Authenticate(std::string("bearer secret-2"), peer)->role, Role::kOperator);
  const std::optional<std::string> bad[] = {std::nullopt, std::string("Bearer secret-3"),
                                            std::string("secret-1"), std::string("Bearer "),
                                            std::string("Bearer secret-1x"),
                                            std::string("Basic c2VjcmV0LTE=")};
  for (const auto& a : bad) {
    auto r = auth.Authenticate(a, peer);
    ASSERT_FALSE(r.ok()) << a.value_or("(none)");
    EXPECT_EQ(r.status().code(), absl::StatusCode::kUnauthenticated) << a.value_or("(none)");
  }
  // Loopback clients need a token too when a tokens file is used.
  EXPECT_EQ(auth.Authenticate(std::nullopt, "ipv4:127.0.0.1:1").status().code(),
            absl::StatusCode::kUnauthenticated);
}

TEST(AuthorizationTest, RolesWriteWhatTheyMay) {
  Principal robot{Role::kRobot, "alpha"};
  Principal op{Role::kOperator, ""};
  Principal admin{Role::kAdmin, ""};
  EXPECT_TRUE(CanWriteRobot(robot, "alpha").ok());
  EXPECT_EQ(CanWriteRobot(robot, "beta").code(), absl::StatusCode::kPermissionDenied);
  EXPECT_EQ(CanWriteRobot(op, "alpha").code(), absl::StatusCode::kPermissionDenied);
  EXPECT_TRUE(CanWriteRobot(admin, "beta").ok());
  EXPECT_TRUE(CanWriteAny(robot).ok());
  EXPECT_EQ(CanWriteAny(op).code(), absl::StatusCode::kPermissionDenied);
  EXPECT_TRUE(CanWriteAny(admin).ok());
  EXPECT_TRUE(CanRead(robot).ok());
  EXPECT_TRUE(CanRead(op).ok());
  EXPECT_TRUE(CanRead(admin).ok());
}

}  // namespace
}  // namespace adit::server
