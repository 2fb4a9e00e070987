#include "data/npz_check.h"

#include <sys/stat.h>

#include "core/torch_api.h"

#include "core/error.h"

namespace mshape::data::detail {
namespace {

std::string expected_str(const std::vector<int64_t>& dims, int64_t n, const std::string& n_from) {
  std::string s = "[";
  bool uses_n = false;
  for (size_t i = 0; i < dims.size(); ++i) {
    if (i) s += ",";
    if (dims[i] == -2) {
      s += "N";
      uses_n = true;
    } else if (dims[i] == -1) {
      s += "*";
    } else {
      s += std::to_string(dims[i]);
    }
  }
  s += "]";
  if (uses_n && n >= 0) s += str_cat(" with N=", n, " (from '", n_from, "')");
  return s;
}

}  // namespace

at::Tensor numeric_key(const io::Npz& npz, const std::string& key, const std::string& file,
                       const std::vector<int64_t>& dims, int64_t n, const std::string& n_from) {
  const io::NpyArray& a = io::npz_get(npz, key, file);
  MSHAPE_CHECK(!a.is_string(), file, ": key '", key, "': expected a numeric array, got ",
               io::dtype_name(a.dtype), " strings");
  bool ok = a.shape.size() == dims.size();
  for (size_t i = 0; ok && i < dims.size(); ++i) {
    if (dims[i] >= 0) ok = a.shape[i] == dims[i];
    if (dims[i] == -2 && n >= 0) ok = a.shape[i] == n;
  }
  MSHAPE_CHECK(ok, file, ": key '", key, "': expected shape ", expected_str(dims, n, n_from),
               ", got ", io::shape_str(a.shape));
  at::Tensor t = a.tensor().to(torch::kFloat32).contiguous();
  MSHAPE_CHECK(torch::isfinite(t).all().item<bool>(), file, ": key '", key,
               "': contains NaN or infinite values");
  return t;
}

std::vector<std::string> string_key(const io::Npz& npz, const std::string& key,
                                    const std::string& file, int64_t n, const std::string& n_from) {
  const io::NpyArray& a = io::npz_get(npz, key, file);
  MSHAPE_CHECK(a.is_string(), file, ": key '", key, "': expected an array of strings, got ",
               io::dtype_name(a.dtype));
  const bool ok = a.shape.size() == 1 && (n < 0 || a.shape[0] == n);
  MSHAPE_CHECK(ok, file, ": key '", key, "': expected shape ", expected_str({-2}, n, n_from),
               ", got ", io::shape_str(a.shape));
  return a.strings();
}

bool file_exists(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

bool dir_exists(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

std::string join_path(const std::string& a, const std::string& b) {
  if (a.empty()) return b;
  if (!b.empty() && b[0] == '/') return b;
  return a.back() == '/' ? a + b : a + "/" + b;
}

}  // namespace mshape::data::detail
