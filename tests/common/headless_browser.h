#pragma once
// A real headless browser for tests of the pages the project writes (the
// demo's 3D viewer, tests/demo/test_viewer.cpp): Debian's chromium, driven
// through the DevTools protocol over --remote-debugging-pipe (fd 3: commands
// in, fd 4: replies and events out, each JSON message ended by a NUL byte),
// so every console message arrives with its level:
//
//   errors()   console.error / console.assert calls, uncaught exceptions and
//              unhandled rejections (Runtime.exceptionThrown), and the
//              browser's own errors (Log.entryAdded level "error": a script
//              that does not load, a WebGL error, ...)
//   console()  every message, "<level>: <text>", for the test's report
//
// WebGL runs on SwiftShader (--use-angle=swiftshader --enable-unsafe-swiftshader),
// so no GPU and no display are needed. Every wait is bounded by one deadline
// (the constructor's timeout): the browser runs under `timeout -k 5`, and a
// test never hangs. Failures (no browser, a protocol error, the deadline)
// throw std::runtime_error with a one-line message.
//
// Strictness, as tests/common/detector_models.h: find_chromium() returns ""
// when there is none; the caller then SKIPs with a WARN, except under CI=true
// (running_under_ci()), where it FAILs.

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

#include "common/test_support.h"
#include "io/json_file.h"

namespace mshape::test {

// $MSHAPE_CHROMIUM, else the first of chromium, chromium-browser on PATH; "".
inline std::string find_chromium() {
  const char* env = std::getenv("MSHAPE_CHROMIUM");
  if (env && *env) return env;
  const char* path = std::getenv("PATH");
  std::string p = path ? path : "/usr/bin:/bin";
  for (const char* name : {"chromium", "chromium-browser"}) {
    size_t start = 0;
    while (start <= p.size()) {
      const size_t end = std::min(p.find(':', start), p.size());
      const std::string dir = p.substr(start, end - start);
      const std::string cand = (dir.empty() ? "." : dir) + "/" + name;
      if (::access(cand.c_str(), X_OK) == 0) return cand;
      start = end + 1;
    }
  }
  return "";
}

inline std::vector<unsigned char> base64_decode(const std::string& s) {
  auto val = [](char c) -> int {
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    if (c == '+') return 62;
    if (c == '/') return 63;
    return -1;
  };
  std::vector<unsigned char> out;
  uint32_t acc = 0;
  int bits = 0;
  for (char c : s) {
    const int v = val(c);
    if (v < 0) continue;  // '=' and whitespace
    acc = (acc << 6) | uint32_t(v);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back(static_cast<unsigned char>((acc >> bits) & 0xFF));
    }
  }
  return out;
}

class HeadlessBrowser {
 public:
  // Starts `exe` headless with a width x height viewport and a fresh profile
  // in a temporary folder, and opens one page (about:blank).
  HeadlessBrowser(const std::string& exe, int width, int height, double timeout_s)
      : deadline_(std::chrono::steady_clock::now() +
                  std::chrono::milliseconds(int64_t(timeout_s * 1000))),
        profile_("mshape_chromium") {
    int in[2], out[2];  // in: we write, browser reads (fd 3); out: browser writes (fd 4)
    if (::pipe(in) != 0 || ::pipe(out) != 0) throw std::runtime_error("pipe() failed");
    const std::string log = profile_.sub("browser.log");
    const std::string secs = std::to_string(int(timeout_s) + 1);
    std::vector<std::string> args = {
        "timeout",
        "-k",
        "5",
        secs,
        exe,
        "--headless",
        "--no-sandbox",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        "--remote-debugging-pipe",
        "--no-first-run",
        "--no-default-browser-check",
        "--disable-extensions",
        "--hide-scrollbars",
        "--mute-audio",
        "--user-data-dir=" + profile_.sub("profile"),
        "--window-size=" + std::to_string(width) + "," + std::to_string(height),
        "about:blank"};
    pid_ = ::fork();
    if (pid_ < 0) throw std::runtime_error("fork() failed");
    if (pid_ == 0) {
      ::setpgid(0, 0);
      // Out of the way of 3 and 4 first, then onto them.
      const int r = ::fcntl(in[0], F_DUPFD, 10), w = ::fcntl(out[1], F_DUPFD, 10);
      ::dup2(r, 3);
      ::dup2(w, 4);
      const int logfd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      if (logfd >= 0) {
        ::dup2(logfd, 1);
        ::dup2(logfd, 2);
      }
      for (int fd = 5; fd < 1024; ++fd) ::close(fd);
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      ::execvp("timeout", argv.data());
      ::_exit(127);
    }
    ::setpgid(pid_, pid_);
    ::close(in[0]);
    ::close(out[1]);
    to_ = in[1];
    from_ = out[0];
    ::signal(SIGPIPE, SIG_IGN);  // a dead browser is a failed write, not a dead test
    nlohmann::json p;
    p["url"] = "about:blank";
    const std::string target =
        call("Target.createTarget", p, false).at("targetId").get<std::string>();
    nlohmann::json a;
    a["targetId"] = target;
    a["flatten"] = true;
    session_ = call("Target.attachToTarget", a, false).at("sessionId").get<std::string>();
    for (const char* m : {"Runtime.enable", "Log.enable", "Page.enable"}) call(m, nlohmann::json());
    nlohmann::json metrics;
    metrics["width"] = width;
    metrics["height"] = height;
    metrics["deviceScaleFactor"] = 1;
    metrics["mobile"] = false;
    call("Emulation.setDeviceMetricsOverride", metrics);
  }

  ~HeadlessBrowser() {
    if (to_ >= 0) {
      try {
        send("Browser.close", nlohmann::json(), false);
      } catch (...) {
      }
    }
    if (pid_ > 0) {
      int status = 0;
      bool done = false;
      for (int i = 0; i < 50 && !done; ++i) {  // 5 s for a clean exit
        done = ::waitpid(pid_, &status, WNOHANG) == pid_;
        if (!done) ::usleep(100000);
      }
      if (!done) {
        ::kill(-pid_, SIGKILL);
        ::waitpid(pid_, &status, 0);
      }
    }
    if (to_ >= 0) ::close(to_);
    if (from_ >= 0) ::close(from_);
  }
  HeadlessBrowser(const HeadlessBrowser&) = delete;
  HeadlessBrowser& operator=(const HeadlessBrowser&) = delete;

  // Loads `url` and waits for its load event (all classic scripts have run).
  void navigate(const std::string& url) {
    nlohmann::json p;
    p["url"] = url;
    loaded_ = false;  // before the call: the event may come before its reply
    const nlohmann::json r = call("Page.navigate", p);
    if (r.contains("errorText"))
      throw std::runtime_error(url + ": " + r.at("errorText").get<std::string>());
    while (!loaded_) handle(receive());
  }

  // The value of a JavaScript expression (returned by value: numbers,
  // strings, booleans, plain objects). An exception in it throws.
  nlohmann::json evaluate(const std::string& expression) {
    nlohmann::json p;
    p["expression"] = expression;
    p["returnByValue"] = true;
    p["awaitPromise"] = true;
    const nlohmann::json r = call("Runtime.evaluate", p);
    if (r.contains("exceptionDetails"))
      throw std::runtime_error("evaluate(" + expression +
                               "): " + describe_exception(r.at("exceptionDetails")));
    const nlohmann::json& res = r.at("result");
    return res.contains("value") ? res.at("value") : nlohmann::json();
  }

  // A left-button drag from (x0, y0) to (x1, y1), viewport pixels, in `steps` moves.
  void drag(double x0, double y0, double x1, double y1, int steps = 10) {
    mouse("mousePressed", x0, y0, 1);
    for (int i = 1; i <= steps; ++i)
      mouse("mouseMoved", x0 + (x1 - x0) * i / steps, y0 + (y1 - y0) * i / steps, 1);
    mouse("mouseReleased", x1, y1, 0);
  }

  // A PNG of the viewport after the next frames have been drawn.
  std::vector<unsigned char> screenshot() {
    evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))");
    nlohmann::json p;
    p["format"] = "png";
    return base64_decode(call("Page.captureScreenshot", p).at("data").get<std::string>());
  }

  const std::vector<std::string>& errors() const { return errors_; }
  const std::vector<std::string>& console() const { return console_; }
  // The browser's own stderr so far (for a failure message).
  std::string browser_log() const {
    try {
      return read_text(profile_.sub("browser.log"));
    } catch (...) {
      return "";
    }
  }

 private:
  std::chrono::steady_clock::time_point deadline_;
  TempDir profile_;
  pid_t pid_ = -1;
  int to_ = -1, from_ = -1;
  int64_t next_id_ = 1;
  std::string session_;
  std::string buffer_;
  bool loaded_ = false;
  std::vector<std::string> errors_, console_;

  void mouse(const char* type, double x, double y, int buttons) {
    nlohmann::json p;
    p["type"] = type;
    p["x"] = x;
    p["y"] = y;
    p["button"] = "left";
    p["buttons"] = buttons;
    p["clickCount"] = 1;
    call("Input.dispatchMouseEvent", p);
  }

  static std::string read_text(const std::string& path) {
    std::string s;
    FILE* f = std::fopen(path.c_str(), "rb");
    if (!f) return s;
    char buf[4096];
    size_t n;
    while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) s.append(buf, n);
    std::fclose(f);
    return s;
  }

  static std::string describe_exception(const nlohmann::json& d) {
    std::string text = d.contains("text") ? d.at("text").get<std::string>() : "exception";
    if (d.contains("exception") && d.at("exception").contains("description"))
      text += " " + d.at("exception").at("description").get<std::string>();
    if (d.contains("url")) text += " (" + d.at("url").get<std::string>() + ")";
    return text;
  }

  int64_t send(const std::string& method, const nlohmann::json& params, bool in_session) {
    nlohmann::json msg;
    const int64_t id = next_id_++;
    msg["id"] = id;
    msg["method"] = method;
    msg["params"] = params.is_null() ? nlohmann::json::object() : params;
    if (in_session) msg["sessionId"] = session_;
    const std::string text = io::dump_json(msg) + std::string(1, '\0');
    size_t done = 0;
    while (done < text.size()) {
      const ssize_t n = ::write(to_, text.data() + done, text.size() - done);
      if (n <= 0) throw std::runtime_error("chromium: cannot send " + method + " (browser gone?)");
      done += size_t(n);
    }
    return id;
  }

  nlohmann::json receive() {
    for (;;) {
      const size_t nul = buffer_.find('\0');
      if (nul != std::string::npos) {
        const std::string text = buffer_.substr(0, nul);
        buffer_.erase(0, nul + 1);
        return io::parse_json_text(text, "chromium DevTools message");
      }
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
                            deadline_ - std::chrono::steady_clock::now())
                            .count();
      if (left <= 0) throw std::runtime_error("chromium: timed out waiting for the browser");
      pollfd pfd{from_, POLLIN, 0};
      const int r = ::poll(&pfd, 1, int(std::min<int64_t>(left, 1000)));
      if (r < 0 && errno != EINTR) throw std::runtime_error("chromium: poll() failed");
      if (r <= 0) continue;
      char buf[65536];
      const ssize_t n = ::read(from_, buf, sizeof buf);
      if (n <= 0) throw std::runtime_error("chromium: the browser closed its pipe (crashed?)");
      buffer_.append(buf, size_t(n));
    }
  }

  static std::string arg_text(const nlohmann::json& a) {
    if (a.contains("value")) {
      const nlohmann::json& v = a.at("value");
      return v.is_string() ? v.get<std::string>() : io::dump_json(v);
    }
    if (a.contains("description")) return a.at("description").get<std::string>();
    return a.contains("type") ? a.at("type").get<std::string>() : "?";
  }

  void handle(const nlohmann::json& m) {
    if (!m.contains("method")) return;
    const std::string& method = m.at("method").get<std::string>();
    const nlohmann::json& p = m.at("params");
    if (method == "Page.loadEventFired") {
      loaded_ = true;
    } else if (method == "Runtime.consoleAPICalled") {
      const std::string type = p.at("type").get<std::string>();
      std::string text;
      for (const auto& a : p.at("args")) text += (text.empty() ? "" : " ") + arg_text(a);
      console_.push_back(type + ": " + text);
      if (type == "error" || type == "assert") errors_.push_back("console." + type + ": " + text);
    } else if (method == "Runtime.exceptionThrown") {
      const std::string text = describe_exception(p.at("exceptionDetails"));
      console_.push_back("exception: " + text);
      errors_.push_back("uncaught: " + text);
    } else if (method == "Log.entryAdded") {
      const nlohmann::json& e = p.at("entry");
      std::string text = e.at("source").get<std::string>() + ": " + e.at("text").get<std::string>();
      if (e.contains("url")) text += " (" + e.at("url").get<std::string>() + ")";
      const std::string level = e.at("level").get<std::string>();
      console_.push_back(level + ": " + text);
      if (level == "error") errors_.push_back("browser error: " + text);
    }
  }

  nlohmann::json call(const std::string& method, const nlohmann::json& params,
                      bool in_session = true) {
    const int64_t id = send(method, params, in_session);
    for (;;) {
      nlohmann::json m = receive();
      if (m.contains("id") && m.at("id").get<int64_t>() == id) {
        if (m.contains("error"))
          throw std::runtime_error("chromium: " + method + ": " + io::dump_json(m.at("error")));
        return m.contains("result") ? m.at("result") : nlohmann::json();
      }
      handle(m);
    }
  }
};

}  // namespace mshape::test
