// Which files `poise view` serves as meshes (deploy/view_files.h): only those the URDF names, under
// its folder after every symlink is resolved; absolute, empty, "." and ".." segments refused by
// spelling. (tests/test_view_server.cpp sends the same paths over HTTP, URL-encoded.)
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "deploy/view_files.h"

namespace poise::view {
namespace {

namespace fs = std::filesystem;

class MeshFilesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::path(::testing::TempDir()) / ("poise_view_files_" + std::to_string(::getpid()));
    fs::remove_all(root_);
    fs::create_directories(root_ / "robot/meshes");
    fs::create_directories(root_ / "robot_evil");  // a sibling whose name starts with the folder's
    std::ofstream(root_ / "robot/meshes/a.stl") << "solid a";
    std::ofstream(root_ / "robot_evil/b.stl") << "solid b";
    std::ofstream(root_ / "secret.txt") << "secret";
    fs::create_symlink("a.stl", root_ / "robot/meshes/inside.stl");
    fs::create_symlink(root_ / "secret.txt", root_ / "robot/meshes/absolute_out.stl");
    fs::create_symlink("../../secret.txt", root_ / "robot/meshes/relative_out.stl");
    fs::create_symlink("../robot_evil", root_ / "robot/sibling");
    fs::create_symlink("/etc", root_ / "robot/etc");
    fs::create_directories(root_ / "robot/dir.stl");
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(root_, ec);
  }
  MeshFiles files() const {
    std::string urdf = "<robot name=\"r\">";
    for (const char* m : {"package://pkg/meshes/a.stl", "meshes/a.stl", "package://pkg/meshes/inside.stl", "package://pkg/meshes/absolute_out.stl",
                          "package://pkg/meshes/relative_out.stl", "package://pkg/sibling/b.stl", "package://pkg/etc/passwd", "/etc/passwd",
                          "file:///etc/passwd", "package://pkg/dir.stl", "package://pkg/meshes/missing.stl"})
      urdf += std::string("<visual><geometry><mesh filename=\"") + m + "\" scale=\"1 1 1\"/></geometry></visual>";
    return MeshFiles(urdf + "</robot>", (root_ / "robot").string());
  }
  fs::path root_;
};

TEST_F(MeshFilesTest, ServesWhatTheUrdfNamesUnderItsFolder) {
  const MeshFiles f = files();
  const std::string a = fs::canonical(root_ / "robot/meshes/a.stl").string();
  EXPECT_EQ(*f.find("pkg/meshes/a.stl"), a);
  EXPECT_EQ(*f.find("meshes/a.stl"), a);
  EXPECT_EQ(*f.find("pkg/meshes/inside.stl"), a);  // a symlink that stays inside
  EXPECT_EQ(f.root(), fs::canonical(root_ / "robot").string());
}

TEST_F(MeshFilesTest, RefusesEverythingElse) {
  const MeshFiles f = files();
  // Spelling: 400.
  for (const std::string& rel : std::vector<std::string>{"", "/etc/passwd", "//etc/passwd", "pkg//meshes/a.stl", "pkg/meshes/a.stl/", "pkg/./meshes/a.stl",
                                "pkg/../robot/meshes/a.stl", "..", "../secret.txt", "pkg/meshes/..", "pkg\\meshes\\a.stl",
                                std::string("pkg/meshes/a.stl\0", 17)}) {
    auto r = f.find(rel);
    ASSERT_FALSE(r.ok()) << rel;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << rel << ": " << r.status().message();
    EXPECT_NE(r.status().message().find("mesh path"), std::string::npos);
  }
  // Well spelled but not served: 404. Symlinks out of the folder (to a file, to a sibling folder
  // whose name shares the prefix, to /etc), a folder, a missing file, a file the URDF does not name.
  for (const char* rel : {"pkg/meshes/absolute_out.stl", "pkg/meshes/relative_out.stl", "pkg/sibling/b.stl", "pkg/etc/passwd", "pkg/dir.stl",
                          "pkg/meshes/missing.stl", "meshes/inside.stl", "secret.txt", "etc/passwd", "proc/self/environ"}) {
    auto r = f.find(rel);
    ASSERT_FALSE(r.ok()) << rel << " -> " << (r.ok() ? *r : "");
    EXPECT_EQ(r.status().code(), StatusCode::kNotFound) << rel << ": " << r.status().message();
  }
}

TEST_F(MeshFilesTest, ListingSaysWhatIsServed) {
  const nlohmann::json l = files().listing();
  EXPECT_TRUE(l["/robot/mesh/pkg/meshes/a.stl"].get<bool>());
  EXPECT_TRUE(l["/robot/mesh/pkg/meshes/inside.stl"].get<bool>());
  for (const char* out : {"/robot/mesh/pkg/meshes/absolute_out.stl", "/robot/mesh/pkg/sibling/b.stl", "/robot/mesh//etc/passwd",
                          "/robot/mesh/file:///etc/passwd", "/robot/mesh/pkg/meshes/missing.stl"})
    EXPECT_FALSE(l[out].get<bool>()) << out;
}

// The folder may change while the view runs: a file swapped for a symlink out is refused then.
TEST_F(MeshFilesTest, ChecksAtEveryRequest) {
  const MeshFiles f = files();
  ASSERT_TRUE(f.find("pkg/meshes/a.stl").ok());
  fs::remove(root_ / "robot/meshes/a.stl");
  fs::create_symlink(root_ / "secret.txt", root_ / "robot/meshes/a.stl");
  EXPECT_FALSE(f.find("pkg/meshes/a.stl").ok());
}

}  // namespace
}  // namespace poise::view
