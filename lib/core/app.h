#pragma once
// The apps' common outer frame: runs `body` and turns an escaping exception
// into one logged line and exit code 1 (torch's c10::Error without its C++
// backtrace), so every app reports failures the same way.

#include <functional>

namespace mshape {

int run_guarded(const std::function<int()>& body);

}  // namespace mshape
