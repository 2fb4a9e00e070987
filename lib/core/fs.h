#pragma once
// Filesystem helpers shared by every module that writes outputs.
// Outputs are written atomically: a temporary file in the same folder,
// fsync, then rename, so a crash never leaves a half-written file.

#include <cstddef>
#include <string>
#include <vector>

namespace mshape {

// Writes `size` bytes to `path` atomically (tmp + fsync + rename). Creates
// missing parent folders. Throws mshape::Error naming the path on failure.
void write_file_atomic(const std::string& path, const void* data, size_t size);
void write_file_atomic(const std::string& path, const std::string& text);

// Reads a whole file; throws mshape::Error("<path>: cannot open: <reason>").
std::vector<unsigned char> read_file(const std::string& path);
std::string read_text_file(const std::string& path);

// Creates a folder and its parents; throws on failure.
void make_dirs(const std::string& path);

}  // namespace mshape
