#pragma once
// One real `armop serve --port 0 --data DIR [extra args]` child process, for the HTTP tests and
// armop-serve-bench. Its stdout goes into a pipe that a reader thread drains for the process's
// whole life: the server prints a status line forever, and a pipe nobody reads fills up and
// blocks the server. The thread parses the printed operator and viewer URLs (port, tokens) and
// keeps the output; stderr goes to the file `DIR-stderr.txt` (appended, so a restart on the same
// data dir keeps what the earlier server wrote), which error messages quote.
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <regex>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace armop::test {

class ServeProcess {
 public:
  /// Starts `exe serve --port 0 --data data extra_args...` and waits until it has printed both
  /// URLs. Throws std::runtime_error (with stdout and stderr so far) if it exits first or does
  /// not print them within `startup_timeout`, a bound only against a server that never comes up.
  ServeProcess(const std::string& exe, const std::filesystem::path& data,
               const std::vector<std::string>& extra_args = {},
               std::chrono::seconds startup_timeout = std::chrono::seconds(120))
      : stderr_path_(data.string() + "-stderr.txt") {
    std::vector<std::string> args = {exe, "serve", "--port", "0", "--data", data.string()};
    args.insert(args.end(), extra_args.begin(), extra_args.end());
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);

    int out[2];
    if (pipe(out) != 0) throw std::runtime_error("pipe() failed");
    pid_ = fork();
    if (pid_ < 0) {
      close(out[0]);
      close(out[1]);
      throw std::runtime_error("fork() failed");
    }
    if (pid_ == 0) {
      dup2(out[1], STDOUT_FILENO);
      const int fd = open(stderr_path_.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
      if (fd >= 0) dup2(fd, STDERR_FILENO);
      close(out[0]);
      close(out[1]);
      execv(argv[0], argv.data());
      _exit(127);
    }
    close(out[1]);
    fd_ = out[0];
    reader_ = std::thread([this] { read_loop(); });

    std::unique_lock lock(mutex_);
    cv_.wait_for(lock, startup_timeout, [&] { return eof_ || has_urls(); });
    if (!has_urls()) {
      const std::string out_text = output_;
      lock.unlock();
      kill9();
      throw std::runtime_error("armop serve did not print its URLs; stdout: " + out_text +
                               " stderr: " + stderr_text());
    }
  }
  ServeProcess(const ServeProcess&) = delete;
  ServeProcess& operator=(const ServeProcess&) = delete;
  ~ServeProcess() { kill9(); }

  int port() const { return port_; }
  const std::string& operator_token() const { return operator_token_; }
  const std::string& viewer_token() const { return viewer_token_; }

  /// stdout so far (after the URLs, only the last part of a very long output is kept).
  std::string output() {
    std::lock_guard lock(mutex_);
    return output_;
  }
  std::string stderr_text() const {
    std::ifstream in(stderr_path_, std::ios::binary);
    std::ostringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }

  /// Sends `sig` and waits for the exit: the exit code (0 is the documented clean stop on
  /// SIGTERM/SIGINT), -1 if killed by a signal. Once stopped, returns the same code again.
  int terminate(int sig = SIGTERM) {
    if (pid_ <= 0) return exit_code_;
    kill(pid_, sig);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
    reader_.join();
    exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    return exit_code_;
  }
  /// A crash: SIGKILL and wait (nothing if already stopped).
  void kill9() {
    if (pid_ > 0) terminate(SIGKILL);
  }

 private:
  void read_loop() {
    char buf[4096];
    while (true) {
      const ssize_t n = read(fd_, buf, sizeof buf);
      if (n <= 0) break;
      std::lock_guard lock(mutex_);
      output_.append(buf, static_cast<std::size_t>(n));
      parse();
      // A status line every few seconds adds up over a long benchmark; keep a tail.
      if (has_urls() && output_.size() > kOutputCap) {
        output_.erase(0, output_.size() - kOutputCap / 4);
      }
      cv_.notify_all();
    }
    close(fd_);
    std::lock_guard lock(mutex_);
    eof_ = true;
    cv_.notify_all();
  }
  bool has_urls() const { return !operator_token_.empty() && !viewer_token_.empty(); }
  // Whole lines only (the trailing \n), so a read that ends mid-token cannot cut a token short.
  void parse() {
    static const std::regex op(R"(operator URL http://127\.0\.0\.1:(\d+)/\?token=([0-9a-f]+)\n)");
    static const std::regex viewer(R"(viewer URL http://127\.0\.0\.1:\d+/\?token=([0-9a-f]+)\n)");
    std::smatch m;
    if (operator_token_.empty() && std::regex_search(output_, m, op)) {
      port_ = std::stoi(m[1]);
      operator_token_ = m[2];
    }
    if (viewer_token_.empty() && std::regex_search(output_, m, viewer)) viewer_token_ = m[1];
  }

  static constexpr std::size_t kOutputCap = std::size_t{1} << 20;

  std::string stderr_path_;
  pid_t pid_ = -1;
  int fd_ = -1;
  int exit_code_ = -1;
  std::thread reader_;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::string output_;
  bool eof_ = false;
  int port_ = 0;
  std::string operator_token_, viewer_token_;
};

}  // namespace armop::test
