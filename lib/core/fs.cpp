#include "core/fs.h"

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include "core/error.h"

namespace fs = std::filesystem;

namespace mshape {

namespace {

std::string errno_text(int err) { return std::strerror(err); }

// Writes all bytes, retrying short writes and EINTR.
bool write_all(int fd, const char* p, size_t n, int* err) {
  while (n > 0) {
    ssize_t w = ::write(fd, p, n);
    if (w < 0) {
      if (errno == EINTR) continue;
      *err = errno;
      return false;
    }
    p += w;
    n -= static_cast<size_t>(w);
  }
  return true;
}

// fsync of the parent folder makes the rename itself durable; failure here is
// not fatal (some filesystems refuse fsync on directories).
void sync_dir(const fs::path& dir) {
  int fd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
}

}  // namespace

void make_dirs(const std::string& path) {
  if (path.empty()) return;
  std::error_code ec;
  fs::create_directories(path, ec);
  if (ec) fail(path, ": cannot create folder: ", ec.message());
  if (!fs::is_directory(path, ec)) fail(path, ": cannot create folder: not a directory");
}

void write_file_atomic(const std::string& path, const void* data, size_t size) {
  MSHAPE_CHECK(!path.empty(), "write_file_atomic: empty path");
  fs::path target(path);
  fs::path dir = target.parent_path();
  if (!dir.empty()) make_dirs(dir.string());

  // Unique temporary name in the same folder (rename is atomic only within
  // one filesystem); pid + random suffix so concurrent writers don't collide.
  std::random_device rd;
  std::string tmp;
  int fd = -1;
  for (int attempt = 0; attempt < 16 && fd < 0; ++attempt) {
    tmp = str_cat(path, ".tmp.", ::getpid(), ".", std::hex, rd());
    fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
    if (fd < 0 && errno != EEXIST) break;
  }
  if (fd < 0) fail(path, ": cannot write: ", errno_text(errno));

  int err = 0;
  bool ok = write_all(fd, static_cast<const char*>(data), size, &err);
  if (ok && ::fsync(fd) != 0) {
    err = errno;
    ok = false;
  }
  if (::close(fd) != 0 && ok) {
    err = errno;
    ok = false;
  }
  if (ok && std::rename(tmp.c_str(), path.c_str()) != 0) {
    err = errno;
    ok = false;
  }
  if (!ok) {
    ::unlink(tmp.c_str());
    fail(path, ": cannot write: ", errno_text(err));
  }
  sync_dir(dir);
}

void write_file_atomic(const std::string& path, const std::string& text) {
  write_file_atomic(path, text.data(), text.size());
}

std::vector<unsigned char> read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(path, ": cannot open: ", errno_text(errno));
  std::error_code ec;
  if (fs::is_directory(path, ec)) fail(path, ": cannot open: is a directory");
  std::vector<unsigned char> out((std::istreambuf_iterator<char>(in)),
                                 std::istreambuf_iterator<char>());
  if (in.bad()) fail(path, ": cannot read: ", errno_text(errno));
  return out;
}

std::string read_text_file(const std::string& path) {
  std::vector<unsigned char> bytes = read_file(path);
  return std::string(bytes.begin(), bytes.end());
}

}  // namespace mshape
