// Access tokens: created once, private (0600), the same after a restart, refused when others can
// read them; role_of tells operator from viewer from anyone else.
#include "armop/server/tokens.hpp"

#include <gtest/gtest.h>
#include <stdlib.h>
#include <sys/stat.h>

#include <filesystem>
#include <fstream>
#include <regex>

#include "armop/model/error.hpp"

namespace armop {
namespace {

namespace fs = std::filesystem;

class TokensTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "armop-tokens-XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    root_ = tmpl;
    dir_ = root_ + "/data";
    file_ = dir_ + "/tokens.json";
  }
  void TearDown() override { fs::remove_all(root_); }

  static unsigned mode_of(const std::string& path) {
    struct stat st {};
    EXPECT_EQ(::stat(path.c_str(), &st), 0) << path;
    return st.st_mode & 0777;
  }

  std::string root_, dir_, file_;
};

TEST_F(TokensTest, CreatedPrivateAtFirstStartAndTheSameAfterReload) {
  const AccessTokens first = load_or_create_tokens(dir_);
  const std::regex hex64("[0-9a-f]{64}");
  EXPECT_TRUE(std::regex_match(first.operator_token, hex64)) << first.operator_token;
  EXPECT_TRUE(std::regex_match(first.viewer_token, hex64)) << first.viewer_token;
  EXPECT_NE(first.operator_token, first.viewer_token);
  EXPECT_EQ(mode_of(file_), 0600u);
  EXPECT_EQ(mode_of(dir_), 0700u);
  // Nothing but the file itself is left (the temporary was linked into place and removed).
  EXPECT_EQ(std::distance(fs::directory_iterator(dir_), fs::directory_iterator()), 1);

  const AccessTokens again = load_or_create_tokens(dir_);
  EXPECT_EQ(again.operator_token, first.operator_token);
  EXPECT_EQ(again.viewer_token, first.viewer_token);
  EXPECT_EQ(mode_of(file_), 0600u);

  // Another directory gets other tokens: they are random, not derived from anything.
  const AccessTokens other = load_or_create_tokens(root_ + "/other");
  EXPECT_NE(other.operator_token, first.operator_token);
  EXPECT_NE(other.viewer_token, first.viewer_token);
}

TEST_F(TokensTest, AFileWrittenByHandIsUsedAsIs) {
  fs::create_directories(dir_);
  const std::string op(64, 'a'), view(64, '5');
  std::ofstream(file_) << R"({"operator_token": ")" << op << R"(", "viewer_token": ")" << view
                       << "\"}\n";
  fs::permissions(file_, fs::perms::owner_read | fs::perms::owner_write);
  const AccessTokens t = load_or_create_tokens(dir_);
  EXPECT_EQ(t.operator_token, op);
  EXPECT_EQ(t.viewer_token, view);
}

TEST_F(TokensTest, RoleOfTellsOperatorViewerAndEveryoneElse) {
  const AccessTokens t = load_or_create_tokens(dir_);
  EXPECT_EQ(role_of(t, t.operator_token), Role::Operator);
  EXPECT_EQ(role_of(t, t.viewer_token), Role::Viewer);
  EXPECT_EQ(role_of(t, ""), Role::None);
  std::string wrong = t.operator_token;
  wrong.back() = wrong.back() == '0' ? '1' : '0';
  EXPECT_EQ(role_of(t, wrong), Role::None);
  wrong = t.viewer_token;
  wrong.front() = wrong.front() == '0' ? '1' : '0';
  EXPECT_EQ(role_of(t, wrong), Role::None);
  EXPECT_EQ(role_of(t, t.operator_token.substr(0, 63)), Role::None);
  EXPECT_EQ(role_of(t, t.operator_token + "0"), Role::None);
  EXPECT_EQ(role_of(t, t.viewer_token + t.operator_token), Role::None);
  // Tokens are exact strings: case matters.
  std::string upper = t.operator_token;
  for (char& c : upper) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  if (upper != t.operator_token) {  // equal only if all 64 characters are digits
    EXPECT_EQ(role_of(t, upper), Role::None);
  }
  // An empty configured token never matches an empty presented one.
  EXPECT_EQ(role_of(AccessTokens{}, ""), Role::None);
  EXPECT_STREQ(to_string(Role::Operator), "operator");
  EXPECT_STREQ(to_string(Role::Viewer), "viewer");
  EXPECT_STREQ(to_string(Role::None), "none");
}

TEST_F(TokensTest, RefusesATokensFileOthersCanRead) {
  const AccessTokens t = load_or_create_tokens(dir_);
  for (const auto mode : {fs::perms(0644), fs::perms(0640), fs::perms(0604)}) {
    fs::permissions(file_, mode);
    try {
      load_or_create_tokens(dir_);
      FAIL() << "accepted mode " << std::oct << static_cast<unsigned>(mode);
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), ErrorKind::Io);
      const std::string what = e.what();
      EXPECT_NE(what.find("chmod 600 " + file_), std::string::npos) << what;
    }
  }
  // Fixed as the message says, the same tokens load again (nothing was replaced).
  fs::permissions(file_, fs::perms(0600));
  EXPECT_EQ(load_or_create_tokens(dir_).operator_token, t.operator_token);
}

TEST_F(TokensTest, RefusesAMalformedFileNamingIt) {
  fs::create_directories(dir_);
  for (const std::string& text :
       {std::string("not json"), std::string(R"({"operator_token": "abc"})"),
        R"({"operator_token": ")" + std::string(64, 'a') + R"(", "viewer_token": ")" +
            std::string(64, 'a') + "\"}",
        R"({"operator_token": ")" + std::string(64, 'A') + R"(", "viewer_token": ")" +
            std::string(64, 'b') + "\"}"}) {
    std::ofstream(file_, std::ios::trunc) << text;
    fs::permissions(file_, fs::perms(0600));
    try {
      load_or_create_tokens(dir_);
      FAIL() << "accepted " << text;
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), ErrorKind::InvalidInput) << e.what();
      EXPECT_NE(std::string(e.what()).find(file_), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace armop
