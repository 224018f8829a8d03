// http_attack: the unauthenticated attacks of issue 27 (items 1 and 2) against adit-server's web
// port, with plain POSIX sockets, printing JSON. For each attack: the server's RSS (VmRSS of
// /proc/PID/status, --pid) before, at its peak (sampled every 20 ms) and after; the latencies of
// probes of `/` and `/map.png` made meanwhile (a new connection each, 10 s timeout); the attack's
// own outcome (status answered, bytes the server took, time to answer or close); pass/fail
// against the bounds (--rss-bound-mb, --latency-bound-s).
//   big_line        one header line of --big-line-mb MB
//   header_flood    --flood-conns connections, each --flood-mb MB of 88-byte header lines
//   slowloris       --slow connections that send a partial header, then a byte every --drip-s
//   idle_reconnect  --idle connections that send nothing and reconnect when closed
//   slow_and_idle   both at once
//   unknown_method  `BREW / HTTP/1.1`
//   http2_preface   the HTTP/2 connection preface
//   content_length  `Content-Length: 1000000000` on a GET
//   pipelined       three GETs of `/` in one write: how many responses come back
// Usage: http_attack --port P --pid PID [--token T] [--attacks a,b,...]
// Thread-safety: a tool; each attack runs its connections on threads of its own.
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <mutex>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

namespace {

using Clock = std::chrono::steady_clock;
using nlohmann::json;

double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

struct Flags {
  std::string host = "127.0.0.1";
  int port = 0;
  int pid = 0;
  std::string token;
  std::string attacks =
      "big_line,header_flood,slowloris,idle_reconnect,slow_and_idle,unknown_method,"
      "http2_preface,content_length,pipelined";
  int big_line_mb = 64;
  int flood_mb = 256;
  int flood_conns = 4;
  int slow = 16;
  int idle = 64;
  double drip_s = 3;
  double duration_s = 15;
  double rss_bound_mb = 64;
  double latency_bound_s = 1;
};

// VmRSS of the server, MB (0 without --pid).
double RssMb(int pid) {
  if (pid <= 0) return 0;
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;
  }
  return 0;
}

// A TCP connection to the server (blocking, with send/receive timeouts), or -1.
int Connect(const Flags& f, double timeout_s = 10) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return -1;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(uint16_t(f.port));
  inet_pton(AF_INET, f.host.c_str(), &addr.sin_addr);
  timeval tv{};
  tv.tv_sec = long(timeout_s);
  tv.tv_usec = long((timeout_s - double(tv.tv_sec)) * 1e6);
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof(tv));
  if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    close(fd);
    return -1;
  }
  return fd;
}

bool SendAll(int fd, const std::string& data) {
  size_t sent = 0;
  while (sent < data.size()) {
    const ssize_t n = send(fd, data.data() + sent, data.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) return false;
    sent += size_t(n);
  }
  return true;
}

// Reads what the server answers until it closes, `until`, or `enough(received)`.
std::string ReadUntil(int fd, Clock::time_point until,
                      const std::function<bool(const std::string&)>& enough) {
  std::string received;
  char buffer[65536];
  while (Clock::now() < until && !enough(received)) {
    pollfd p{fd, POLLIN, 0};
    const int ms = int(std::max(1.0, Seconds(until - Clock::now()) * 1000));
    if (poll(&p, 1, ms) <= 0) break;
    const ssize_t n = recv(fd, buffer, sizeof(buffer), 0);
    if (n <= 0) break;
    received.append(buffer, size_t(n));
  }
  return received;
}

// The number of complete responses at the start of `data` (Content-Length framed).
int CompleteResponses(const std::string& data) {
  int count = 0;
  size_t at = 0;
  while (true) {
    const size_t end = data.find("\r\n\r\n", at);
    if (end == std::string::npos) return count;
    std::string head = data.substr(at, end - at);
    std::transform(head.begin(), head.end(), head.begin(), ::tolower);
    size_t length = 0;
    if (size_t p = head.find("content-length:"); p != std::string::npos) {
      length = std::stoul(head.substr(p + 15));
    }
    if (data.size() < end + 4 + length) return count;
    at = end + 4 + length;
    ++count;
  }
}

// The status of the first response in `data`, 0 if none.
int StatusOf(const std::string& data) {
  if (data.rfind("HTTP/1.", 0) != 0 || data.size() < 12) return 0;
  return std::atoi(data.c_str() + 9);
}

struct Probe {
  std::string path;
  int status = 0;      // 0: no answer
  double latency_s = 0;
};

Probe ProbeOnce(const Flags& f, const std::string& path) {
  Probe probe{path};
  const auto t0 = Clock::now();
  const int fd = Connect(f);
  if (fd >= 0) {
    std::string request = "GET " + path + " HTTP/1.1\r\nHost: x\r\nConnection: close\r\n";
    if (!f.token.empty()) request += "Authorization: Bearer " + f.token + "\r\n";
    SendAll(fd, request + "\r\n");
    const std::string answer = ReadUntil(fd, t0 + std::chrono::seconds(10), [](const std::string& d) {
      return CompleteResponses(d) >= 1;
    });
    probe.status = CompleteResponses(answer) >= 1 ? StatusOf(answer) : 0;
    close(fd);
  }
  probe.latency_s = Seconds(Clock::now() - t0);
  return probe;
}

// Samples the RSS and probes `/` and `/map.png` while an attack runs.
class Monitor {
 public:
  explicit Monitor(const Flags& f) : f_(f), before_mb_(RssMb(f.pid)), peak_mb_(before_mb_) {
    sampler_ = std::thread([this] {
      while (!done_.load()) {
        const double rss = RssMb(f_.pid);
        {
          std::lock_guard<std::mutex> lock(mutex_);
          peak_mb_ = std::max(peak_mb_, rss);
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
    });
    prober_ = std::thread([this] {
      // Let the attack take hold first.
      std::this_thread::sleep_for(std::chrono::milliseconds(500));
      while (!done_.load()) {
        for (const char* path : {"/", "/map.png"}) {
          Probe p = ProbeOnce(f_, path);
          std::lock_guard<std::mutex> lock(mutex_);
          probes_.push_back(p);
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(250));
      }
    });
  }

  // Ends sampling; the RSS "after" is read `settle_s` later.
  json Finish(double settle_s = 2) {
    done_.store(true);
    prober_.join();
    sampler_.join();
    std::this_thread::sleep_for(std::chrono::duration<double>(settle_s));
    json out;
    out["rss_before_mb"] = before_mb_;
    out["rss_peak_mb"] = peak_mb_;
    out["rss_after_mb"] = RssMb(f_.pid);
    int answered = 0;
    double worst = 0;
    json list = json::array();
    for (const Probe& p : probes_) {
      if (p.status > 0) ++answered;
      worst = std::max(worst, p.latency_s);
      list.push_back({{"path", p.path}, {"status", p.status}, {"latency_s", p.latency_s}});
    }
    out["probes"] = probes_.size();
    out["probes_answered"] = answered;
    out["probe_max_latency_s"] = worst;
    const bool rss_ok = peak_mb_ - before_mb_ <= f_.rss_bound_mb &&
                        out["rss_after_mb"].get<double>() - before_mb_ <= f_.rss_bound_mb;
    const bool probes_ok = !probes_.empty() && answered == int(probes_.size()) &&
                           worst < f_.latency_bound_s;
    out["rss_pass"] = rss_ok;
    out["probes_pass"] = probes_ok;
    return out;
  }

 private:
  const Flags& f_;
  std::atomic<bool> done_{false};
  std::mutex mutex_;
  double before_mb_;
  double peak_mb_;
  std::vector<Probe> probes_;
  std::thread sampler_;
  std::thread prober_;
};

// Sends `head`, then `blocks` of `block`, then `tail`; reports what the server took and said.
json SendLarge(const Flags& f, const std::string& head, const std::string& block, int blocks,
               const std::string& tail) {
  json out;
  const auto t0 = Clock::now();
  const int fd = Connect(f, 30);
  if (fd < 0) return {{"error", "cannot connect"}};
  double sent_mb = 0;
  bool ok = SendAll(fd, head);
  for (int i = 0; ok && i < blocks; ++i) {
    ok = SendAll(fd, block);
    if (ok) sent_mb += double(block.size()) / (1 << 20);
  }
  if (ok) ok = SendAll(fd, tail);
  const std::string answer = ReadUntil(fd, Clock::now() + std::chrono::seconds(10),
                                       [](const std::string& d) { return CompleteResponses(d) >= 1; });
  close(fd);
  out["sent_mb"] = sent_mb;
  out["all_sent"] = ok;
  out["status"] = StatusOf(answer);
  out["seconds"] = Seconds(Clock::now() - t0);
  return out;
}

json BigLine(const Flags& f) {
  Monitor monitor(f);
  json r = SendLarge(f, "GET / HTTP/1.1\r\nHost: x\r\nX-Big: ", std::string(1 << 20, 'v'),
                     f.big_line_mb, "\r\n\r\n");
  json out = monitor.Finish();
  out["connection"] = r;
  out["pass"] = out["rss_pass"].get<bool>() && r["status"].get<int>() != 200;
  return out;
}

json HeaderFlood(const Flags& f) {
  // 1 MB blocks of 88-byte lines "X-Hnnnnnnn: vvvv...\r\n".
  std::string block;
  int line = 0;
  while (block.size() + 88 <= (1 << 20)) {
    char name[16];
    std::snprintf(name, sizeof(name), "X-H%07d: ", line++);
    block += name;
    block += std::string(88 - 2 - std::string(name).size(), 'v');
    block += "\r\n";
  }
  Monitor monitor(f);
  std::vector<json> results(size_t(f.flood_conns));
  std::vector<std::thread> threads;
  for (int i = 0; i < f.flood_conns; ++i) {
    threads.emplace_back([&, i] {
      results[size_t(i)] = SendLarge(f, "GET / HTTP/1.1\r\nHost: x\r\n", block, f.flood_mb, "\r\n");
    });
  }
  for (std::thread& t : threads) t.join();
  json out = monitor.Finish();
  out["connections"] = results;
  bool refused = true;
  for (const json& r : results) refused = refused && r.value("status", 0) != 200;
  out["pass"] = out["rss_pass"].get<bool>() && refused;
  return out;
}

// Keeps `n` connections open for --duration-s: `start` is sent on connecting, `drip` every
// `interval_s` (none if empty); a connection the server closes is counted and reopened.
struct Holders {
  std::atomic<int> closed_by_server{0}, opened{0};
  std::vector<std::thread> threads;

  void Hold(const Flags& f, int n, const std::string& start, const std::string& drip,
            double interval_s) {
    const auto end = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                        std::chrono::duration<double>(f.duration_s));
    const auto every = std::chrono::duration_cast<Clock::duration>(
        std::chrono::duration<double>(std::max(interval_s, 0.001)));
    for (int i = 0; i < n; ++i) {
      threads.emplace_back([&f, this, end, every, start, drip] {
        while (Clock::now() < end) {
          const int fd = Connect(f, 1);
          if (fd < 0) {
            std::this_thread::sleep_for(std::chrono::milliseconds(100));
            continue;
          }
          ++opened;
          bool alive = start.empty() || SendAll(fd, start);
          auto next_drip = Clock::now() + every;
          while (alive && Clock::now() < end) {
            pollfd p{fd, POLLIN, 0};
            if (poll(&p, 1, 50) > 0) {
              char c[4096];
              if (recv(fd, c, sizeof(c), 0) <= 0) alive = false;  // closed (or answered)
            }
            if (alive && !drip.empty() && Clock::now() >= next_drip) {
              alive = SendAll(fd, drip);
              next_drip += every;
            }
          }
          if (!alive) ++closed_by_server;
          close(fd);
        }
      });
    }
  }
  json Join() {
    for (std::thread& t : threads) t.join();
    return {{"opened", opened.load()}, {"closed_by_server", closed_by_server.load()}};
  }
};

// --slow slowloris connections (a partial header, then a byte every --drip-s) and/or --idle
// connections that send nothing, for --duration-s, with the probes.
json SlowAndIdle(const Flags& f, int slow, int idle) {
  Monitor monitor(f);
  Holders slow_holders, idle_holders;
  slow_holders.Hold(f, slow, "GET / HTTP/1.1\r\nHost: x\r\nX-Slow: ", "v", f.drip_s);
  idle_holders.Hold(f, idle, "", "", 0);
  json slow_result = slow_holders.Join();
  json idle_result = idle_holders.Join();
  json out = monitor.Finish(0.5);
  if (slow > 0) out["slow"] = slow_result;
  if (idle > 0) out["idle"] = idle_result;
  out["pass"] = out["probes_pass"].get<bool>() && out["rss_pass"].get<bool>();
  return out;
}

// One request: its status, the time until the server answered and until it closed (how long
// the request holds the connection, and with a thread-per-connection server a thread).
json OneRequest(const Flags& f, const std::string& request, const std::vector<int>& wanted) {
  Monitor monitor(f);
  const auto t0 = Clock::now();
  const int fd = Connect(f);
  json r;
  if (fd >= 0) {
    SendAll(fd, request);
    const std::string answer = ReadUntil(fd, t0 + std::chrono::seconds(15),
                                         [](const std::string& d) { return CompleteResponses(d) >= 1; });
    r["status"] = StatusOf(answer);
    r["answer_s"] = Seconds(Clock::now() - t0);
    ReadUntil(fd, t0 + std::chrono::seconds(15), [](const std::string&) { return false; });
    r["closed_s"] = Seconds(Clock::now() - t0);
    close(fd);
  }
  json out = monitor.Finish(0);
  out["request"] = r;
  const int status = r.value("status", 0);
  const bool status_ok =
      std::find(wanted.begin(), wanted.end(), status) != wanted.end() || status == 0;
  out["pass"] = status_ok && r.value("answer_s", 99.0) < f.latency_bound_s &&
                r.value("closed_s", 99.0) < f.latency_bound_s;
  return out;
}

json Pipelined(const Flags& f) {
  Monitor monitor(f);
  const int fd = Connect(f);
  json r;
  if (fd >= 0) {
    const std::string get = "GET / HTTP/1.1\r\nHost: x\r\n\r\n";
    SendAll(fd, get + get + get);
    const std::string answer = ReadUntil(fd, Clock::now() + std::chrono::seconds(5),
                                         [](const std::string& d) { return CompleteResponses(d) >= 3; });
    r["responses"] = CompleteResponses(answer);
    close(fd);
  }
  json out = monitor.Finish(0);
  out["request"] = r;
  out["pass"] = r.value("responses", 0) == 3;
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  Flags f;
  CLI::App app("http_attack: issue 27's unauthenticated attacks on the web port, as JSON");
  app.add_option("--host", f.host, "server address (IPv4)");
  app.add_option("--port", f.port, "server's web port")->required();
  app.add_option("--pid", f.pid, "server's pid, for its RSS (/proc/PID/status)");
  app.add_option("--token", f.token, "Bearer token for the /map.png probes");
  app.add_option("--attacks", f.attacks, "comma-separated attacks to run");
  app.add_option("--big-line-mb", f.big_line_mb, "size of the one header line, MB");
  app.add_option("--flood-mb", f.flood_mb, "header lines per flood connection, MB");
  app.add_option("--flood-conns", f.flood_conns, "parallel flood connections");
  app.add_option("--slow", f.slow, "slowloris connections");
  app.add_option("--idle", f.idle, "idle connections");
  app.add_option("--drip-s", f.drip_s, "slowloris: seconds between bytes");
  app.add_option("--duration-s", f.duration_s, "slowloris and idle: how long");
  app.add_option("--rss-bound-mb", f.rss_bound_mb, "pass: RSS growth at most this, MB");
  app.add_option("--latency-bound-s", f.latency_bound_s, "pass: probes and refusals within this, s");
  CLI11_PARSE(app, argc, argv);

  const std::map<std::string, std::function<json()>> attacks = {
      {"big_line", [&] { return BigLine(f); }},
      {"header_flood", [&] { return HeaderFlood(f); }},
      {"slowloris", [&] { return SlowAndIdle(f, f.slow, 0); }},
      {"idle_reconnect", [&] { return SlowAndIdle(f, 0, f.idle); }},
      {"slow_and_idle", [&] { return SlowAndIdle(f, f.slow, f.idle); }},
      {"unknown_method",
       [&] { return OneRequest(f, "BREW / HTTP/1.1\r\nHost: x\r\n\r\n", {405, 501}); }},
      {"http2_preface",
       [&] { return OneRequest(f, "PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n", {400, 505}); }},
      {"content_length",
       [&] {
         return OneRequest(
             f, "GET / HTTP/1.1\r\nHost: x\r\nContent-Length: 1000000000\r\n\r\n", {413});
       }},
      {"pipelined", [&] { return Pipelined(f); }},
  };
  json report;
  std::stringstream list(f.attacks);
  std::string name;
  while (std::getline(list, name, ',')) {
    auto attack = attacks.find(name);
    if (attack == attacks.end()) {
      std::cerr << "--attacks: unknown attack '" << name << "'\n";
      return 2;
    }
    json r = attack->second();
    report[name] = r;
    std::cerr << name << ": " << (r["pass"].get<bool>() ? "pass" : "FAIL") << "\n";
  }
  std::ifstream load("/proc/loadavg");
  std::string loadavg;
  std::getline(load, loadavg);
  report["loadavg"] = loadavg;
  std::cout << report.dump(2) << "\n";
  return 0;
}
