#include <catch2/catch.hpp>

#include <filesystem>
#include <string>

#include <unistd.h>

#include "common/test_support.h"
#include "core/error.h"
#include "core/fs.h"

namespace fs = std::filesystem;

namespace {
using mshape::test::TempDir;
}  // namespace

TEST_CASE("write_file_atomic writes content, creates parents and leaves no temp file") {
  TempDir tmp;
  std::string path = (tmp.path / "a" / "b" / "out.txt").string();
  mshape::write_file_atomic(path, std::string("hello\n"));
  REQUIRE(mshape::read_text_file(path) == "hello\n");

  // Overwrite replaces the content completely.
  std::string binary("\x00\x01\xff", 3);
  mshape::write_file_atomic(path, binary.data(), binary.size());
  auto bytes = mshape::read_file(path);
  REQUIRE(bytes.size() == 3);
  CHECK(bytes[0] == 0);
  CHECK(bytes[2] == 0xff);

  int entries = 0;
  for (const auto& e : fs::directory_iterator(tmp.path / "a" / "b")) {
    (void)e;
    ++entries;
  }
  CHECK(entries == 1);  // only out.txt, no leftover .tmp
}

TEST_CASE("write_file_atomic with empty content") {
  TempDir tmp;
  std::string path = (tmp.path / "empty.bin").string();
  mshape::write_file_atomic(path, nullptr, 0);
  CHECK(mshape::read_file(path).empty());
}

TEST_CASE("write_file_atomic fails with the path in the message") {
  TempDir tmp;
  // Parent is a regular file, so the folder cannot be created.
  std::string blocker = (tmp.path / "file").string();
  mshape::write_file_atomic(blocker, std::string("x"));
  std::string bad = blocker + "/sub/out.txt";
  CHECK_THROWS_WITH(mshape::write_file_atomic(bad, std::string("y")),
                    Catch::Contains(blocker) && Catch::Contains("cannot create folder"));

  // Target is an existing folder: the rename fails and the temp file is removed.
  fs::path dir = tmp.path / "dir";
  fs::create_directories(dir);
  CHECK_THROWS_WITH(mshape::write_file_atomic(dir.string(), std::string("w")),
                    Catch::Contains("dir: cannot write"));
  int entries = 0;
  for (const auto& e : fs::directory_iterator(tmp.path)) {
    (void)e;
    ++entries;
  }
  CHECK(entries == 2);  // "file" and "dir" only

  if (::geteuid() != 0) {  // root ignores permissions
    fs::path ro = tmp.path / "ro";
    fs::create_directories(ro);
    fs::permissions(ro, fs::perms::owner_read | fs::perms::owner_exec);
    CHECK_THROWS_WITH(mshape::write_file_atomic((ro / "x.txt").string(), std::string("z")),
                      Catch::Contains("x.txt: cannot write"));
    fs::permissions(ro, fs::perms::owner_all);
  }
}

TEST_CASE("read_file names the path when it cannot open") {
  TempDir tmp;
  std::string missing = (tmp.path / "missing.txt").string();
  CHECK_THROWS_WITH(mshape::read_file(missing),
                    Catch::Contains(missing) && Catch::Contains("cannot open"));
  CHECK_THROWS_AS(mshape::read_text_file(tmp.path.string()), mshape::Error);
}

TEST_CASE("make_dirs creates nested folders and is idempotent") {
  TempDir tmp;
  std::string d = (tmp.path / "x" / "y" / "z").string();
  mshape::make_dirs(d);
  mshape::make_dirs(d);
  CHECK(fs::is_directory(d));
}
