#pragma once
// Internal helpers of the dataset readers: key lookup and shape validation
// with one-line errors naming the file and key.

#include <cstdint>
#include <string>
#include <vector>

#include <ATen/core/Tensor.h>

#include "io/npy.h"

namespace mshape::data::detail {

// The numeric array `key` of `npz` as a float32 tensor; its shape must match
// `dims` where -1 is "any" and -2 is "the sample count n" (n < 0: any, and n
// is taken from this array's first dimension). Throws
//   "<file>: key '<key>': expected shape [N,10] with N=311 (from '<n_from>'), got [311,9]".
at::Tensor numeric_key(const io::Npz& npz, const std::string& key, const std::string& file,
                       const std::vector<int64_t>& dims, int64_t n, const std::string& n_from);

// The string array `key` (unicode or bytes), 1-D of length n (n < 0: any).
std::vector<std::string> string_key(const io::Npz& npz, const std::string& key,
                                    const std::string& file, int64_t n, const std::string& n_from);

bool file_exists(const std::string& path);
bool dir_exists(const std::string& path);
std::string join_path(const std::string& a, const std::string& b);

}  // namespace mshape::data::detail
