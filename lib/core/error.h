#pragma once
// Errors: one exception type for every user-facing failure. Messages are one
// line and name the file, key or option at fault, e.g.
//   "labels.npz: key 'shapes': expected shape [N,10], got [311,9]".
// Internal invariants use assert(); user input is checked with MSHAPE_CHECK.

#include <sstream>
#include <stdexcept>
#include <string>

namespace mshape {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& msg) : std::runtime_error(msg) {}
};

namespace detail {
inline void append(std::ostringstream&) {}
template <class T, class... Rest>
void append(std::ostringstream& os, const T& v, const Rest&... rest) {
  os << v;
  append(os, rest...);
}
}  // namespace detail

// Concatenates the arguments with operator<< into one string.
template <class... Args>
std::string str_cat(const Args&... args) {
  std::ostringstream os;
  detail::append(os, args...);
  return os.str();
}

// Throws mshape::Error with the concatenated message.
template <class... Args>
[[noreturn]] void fail(const Args&... args) {
  throw Error(str_cat(args...));
}

}  // namespace mshape

// Checks a condition on user input; throws mshape::Error(message) if false.
#define MSHAPE_CHECK(cond, ...)               \
  do {                                        \
    if (!(cond)) ::mshape::fail(__VA_ARGS__); \
  } while (0)
