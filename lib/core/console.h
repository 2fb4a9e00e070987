#pragma once
// Internal: coordination between the console log sink (core/log.cpp) and an
// in-place progress bar (core/progress.cpp) sharing stdout. Not for use
// outside core.

#include <mutex>
#include <string>

namespace mshape::detail {

// Guards every write to stdout by the log sink and the progress bar.
std::mutex& console_mutex();

// The progress line currently drawn in place on the terminal ("" = none).
// Requires console_mutex() to be held.
void set_live_progress_line(const std::string& line);

// Erases the live line (before a log message) and puts it back afterwards.
// Both require console_mutex() to be held.
void erase_live_line();
void redraw_live_line();

// True when stdout is a terminal.
bool stdout_is_tty();

}  // namespace mshape::detail
