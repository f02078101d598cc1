// Child processes for the tests that run the real binaries: a child whose
// output goes to files, a child whose stdout the test reads line by line,
// and a shell command run for its output. A child is always ended when its
// handle goes, so a failing assertion never leaves a service behind.
#pragma once

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace raf::test {

// A binary of this build tree, e.g. binary("services/referee/raf-referee").
inline std::string binary(const std::string& relative) {
  return std::string(RAF_BINARY_DIR) + "/" + relative;
}

// A wait status as a shell reports it: the exit code, or 128 + the signal.
inline int exit_code_of(int status) {
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

inline std::string read_file(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

namespace detail {

// In the child: exec argv[0], or exit 127 as a shell does.
[[noreturn]] inline void exec(std::vector<std::string>& argv) {
  std::vector<char*> args;
  for (auto& a : argv) args.push_back(a.data());
  args.push_back(nullptr);
  ::execv(args[0], args.data());
  ::_exit(127);
}

inline void redirect(const std::filesystem::path& path, int target, int flags) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | flags, 0644);
  if (fd >= 0) {
    ::dup2(fd, target);
    ::close(fd);
  }
}

// The parent's half of a child: signals, waits, and the exit code.
class Child {
 public:
  Child() = default;
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;

  pid_t pid() const { return pid_; }
  bool started() const { return pid_ > 0 || done_; }
  bool running() {
    if (pid_ <= 0) return false;
    return wait(std::chrono::milliseconds(0)) < 0;
  }
  void signal(int sig) {
    if (pid_ > 0) ::kill(pid_, sig);
  }
  // The exit code (see exit_code_of), or -1 when still running after `timeout`.
  int wait(std::chrono::milliseconds timeout) {
    if (pid_ <= 0) return done_ ? code_ : -1;
    const auto until = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      int status = 0;
      if (::waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        done_ = true;
        code_ = exit_code_of(status);
        return code_;
      }
      if (std::chrono::steady_clock::now() >= until) return -1;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
  }
  // Sends `sig`, waits up to `grace` for the exit, then SIGKILL; the exit code.
  int stop(int sig = SIGTERM, std::chrono::milliseconds grace = std::chrono::seconds(3)) {
    if (pid_ <= 0) return done_ ? code_ : -1;
    signal(sig);
    if (const int code = wait(grace); code >= 0) return code;
    signal(SIGKILL);
    int status = 0;
    ::waitpid(pid_, &status, 0);
    pid_ = -1;
    done_ = true;
    code_ = exit_code_of(status);
    return code_;
  }
  // The exit code once it has exited (-1 before).
  int exit_code() const { return done_ ? code_ : -1; }

 protected:
  ~Child() { stop(SIGKILL, std::chrono::seconds(2)); }
  pid_t pid_ = -1;

 private:
  bool done_ = false;
  int code_ = -1;
};

}  // namespace detail

// A child with its output in files: stdout and stderr appended to one log, or
// each truncated into its own file.
class Process : public detail::Child {
 public:
  Process(std::vector<std::string> argv, const std::filesystem::path& log) : out_(log), err_(log) {
    start(argv, O_APPEND);
  }
  Process(std::vector<std::string> argv, std::filesystem::path out, std::filesystem::path err)
      : out_(std::move(out)), err_(std::move(err)) {
    start(argv, O_TRUNC);
  }
  ~Process() = default;

  std::string log() const { return read_file(out_); }
  std::string out() const { return read_file(out_); }
  std::string err() const { return read_file(err_); }

 private:
  void start(std::vector<std::string>& argv, int flags) {
    std::fflush(nullptr);  // unflushed output would be written again by the child
    pid_ = ::fork();
    if (pid_ < 0) throw std::runtime_error("fork failed");
    if (pid_ == 0) {
      detail::redirect(out_, STDOUT_FILENO, flags);
      if (err_ == out_)
        ::dup2(STDOUT_FILENO, STDERR_FILENO);
      else
        detail::redirect(err_, STDERR_FILENO, flags);
      detail::exec(argv);
    }
  }
  std::filesystem::path out_, err_;
};

// A child whose stdout the test reads line by line (stderr stays the test's).
class PipedProcess : public detail::Child {
 public:
  explicit PipedProcess(std::vector<std::string> argv) {
    int fds[2];
    if (::pipe2(fds, O_CLOEXEC) != 0) return;
    std::fflush(nullptr);
    pid_ = ::fork();
    if (pid_ == 0) {
      ::dup2(fds[1], STDOUT_FILENO);  // dup2 clears O_CLOEXEC on the copy
      detail::exec(argv);
    }
    ::close(fds[1]);
    if (pid_ < 0) {
      ::close(fds[0]);
      return;
    }
    fd_ = fds[0];
  }
  ~PipedProcess() {
    stop(SIGKILL, std::chrono::seconds(2));
    if (fd_ >= 0) ::close(fd_);
  }

  // The next line, or nullopt after `timeout` or at the end of its output.
  std::optional<std::string> read_line(std::chrono::milliseconds timeout) {
    const auto until = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      if (auto nl = buffer_.find('\n'); nl != std::string::npos) {
        std::string line = buffer_.substr(0, nl);
        buffer_.erase(0, nl + 1);
        return line;
      }
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          until - std::chrono::steady_clock::now());
      if (left.count() <= 0 || fd_ < 0) return std::nullopt;
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, static_cast<int>(left.count()) + 1) <= 0) continue;
      std::array<char, 4096> chunk{};
      const ssize_t n = ::read(fd_, chunk.data(), chunk.size());
      if (n <= 0) return std::nullopt;
      buffer_.append(chunk.data(), static_cast<std::size_t>(n));
    }
  }
  // The lines before the next `end` line, or nullopt after `timeout`.
  std::optional<std::vector<std::string>> read_until(const std::string& end,
                                                     std::chrono::milliseconds timeout) {
    const auto until = std::chrono::steady_clock::now() + timeout;
    std::vector<std::string> lines;
    for (;;) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          until - std::chrono::steady_clock::now());
      auto line = read_line(left);
      if (!line) return std::nullopt;
      if (*line == end) return lines;
      lines.push_back(std::move(*line));
    }
  }

 private:
  int fd_ = -1;
  std::string buffer_;
};

struct CommandOutput {
  int exit_code = -1;
  std::string out;
};

// Runs a shell command line, capturing stdout (stderr goes to the test log).
inline CommandOutput run_capture(const std::string& command_line) {
  CommandOutput r;
  std::fflush(nullptr);
  FILE* p = ::popen(command_line.c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buf{};
  std::size_t n = 0;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  r.exit_code = exit_code_of(::pclose(p));
  return r;
}

}  // namespace raf::test
