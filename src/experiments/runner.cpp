// Sweeps, shards, resume and results folders (see runner.hpp).
#include "rkhs/experiments/runner.hpp"

#include <fcntl.h>
#include <omp.h>
#include <signal.h>
#include <unistd.h>

#include <cerrno>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <set>
#include <sstream>
#include <thread>
#include <type_traits>

#include "rkhs/base/atomic_file.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/input_file.hpp"
#include "rkhs/base/process.hpp"
#include "rkhs/base/threads.hpp"

namespace rkhs::experiments {
namespace fs = std::filesystem;
namespace {

std::vector<std::string> SplitDots(std::string_view path) {
  std::vector<std::string> parts;
  std::string cur;
  for (char c : path) {
    if (c == '.') {
      parts.push_back(cur);
      cur.clear();
    } else {
      cur += c;
    }
  }
  parts.push_back(cur);
  for (const auto& p : parts)
    if (p.empty()) throw Error("config key '" + std::string(path) + "': empty component");
  return parts;
}

// Sets config[a][b]...[z] = value, creating tables on the way.
void SetPath(toml::table& config, std::string_view path, const toml::node& value) {
  const auto parts = SplitDots(path);
  toml::table* t = &config;
  for (std::size_t k = 0; k + 1 < parts.size(); ++k) {
    toml::node* child = t->get(parts[k]);
    if (child == nullptr) {
      t->insert_or_assign(parts[k], toml::table{});
      child = t->get(parts[k]);
    }
    if (!child->is_table())
      throw Error("config key '" + std::string(path) + "': '" + parts[k] + "' is not a table");
    t = child->as_table();
  }
  value.visit([&](auto&& v) { t->insert_or_assign(parts.back(), v); });
}

nlohmann::json ToJson(const toml::node& node) {
  if (auto v = node.as_integer()) return v->get();
  if (auto v = node.as_floating_point()) return v->get();
  if (auto v = node.as_boolean()) return v->get();
  if (auto v = node.as_string()) return v->get();
  throw Error("sweep values must be numbers, booleans or strings");
}

std::string ValueText(const nlohmann::json& v) {
  if (v.is_number_float()) {
    char buf[64];
    auto [end, ec] = std::to_chars(buf, buf + sizeof buf, v.get<double>());
    (void)ec;
    return std::string(buf, end);
  }
  if (v.is_string()) return v.get<std::string>();
  return v.dump();
}

// "schedule.power" -> "schedule_power"; "seed" stays.
std::string ParamName(std::string_view key) {
  std::string s(key);
  std::replace(s.begin(), s.end(), '.', '_');
  return s;
}

std::string SafeId(std::string s) {
  for (char& c : s)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' || c == '_' ||
          c == '+'))
      c = '~';
  return s;
}

std::string GetString(const toml::table& t, std::string_view section, std::string_view key) {
  if (auto v = t[section][key].value<std::string>()) return *v;
  throw Error("config: missing [" + std::string(section) + "] " + std::string(key));
}

void WriteTextAtomically(const fs::path& path, const std::string& text) {
  base::WriteTextAtomically(path.string(), text);
}

std::string Now() {
  const auto t = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return buf;
}

std::string FormatScalar(const toml::node& node) {
  if (auto v = node.as_floating_point()) {
    const double x = v->get();
    if (std::isnan(x)) return "nan";
    if (std::isinf(x)) return x > 0 ? "inf" : "-inf";
    char buf[64];
    auto [end, ec] = std::to_chars(buf, buf + sizeof buf, x);
    (void)ec;
    std::string text(buf, end);
    if (text.find_first_of(".eE") == std::string::npos) text += ".0";  // stays a float
    return text;
  }
  if (auto a = node.as_array()) {
    std::string text = "[";
    for (std::size_t i = 0; i < a->size(); ++i) text += (i ? ", " : "") + FormatScalar(*a->get(i));
    return text + "]";
  }
  std::ostringstream os;
  node.visit([&](auto&& v) { os << v; });
  return os.str();
}

void FormatTable(const toml::table& t, const std::string& prefix, std::ostringstream& os) {
  for (const auto& [k, v] : t)
    if (!v.is_table()) os << k.str() << " = " << FormatScalar(v) << "\n";
  for (const auto& [k, v] : t) {
    if (!v.is_table()) continue;
    const std::string name =
        prefix.empty() ? std::string(k.str()) : prefix + "." + std::string(k.str());
    os << "\n[" << name << "]\n";
    FormatTable(*v.as_table(), name, os);
  }
}

// True if process `pid` exists (kill with signal 0; EPERM means it exists but is not ours).
bool ProcessAlive(long pid) {
  if (pid <= 0) return false;
  return ::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM;
}

// The pid of a temporary folder's name .tmp-<run>-<pid> (0 when it is not one).
long TemporaryOwner(const std::string& name) {
  if (name.rfind(".tmp-", 0) != 0) return 0;
  const std::size_t dash = name.rfind('-');
  if (dash <= 4) return 0;
  char* end = nullptr;
  const long pid = std::strtol(name.c_str() + dash + 1, &end, 10);
  return *end == '\0' ? pid : 0;
}

// Removes the .tmp-<run>-<pid> folders that dead processes left in `exp_dir` (a killed run);
// returns how many. Folders of live processes (a concurrent sweep) are left alone, and with
// `keep_checkpoints` (--resume) those holding a checkpoint, which their run adopts.
int RemoveStaleTemporaries(const fs::path& exp_dir, bool keep_checkpoints) {
  int removed = 0;
  std::error_code ec;
  if (!fs::is_directory(exp_dir, ec)) return 0;
  for (const auto& entry : fs::directory_iterator(exp_dir, ec)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind(".tmp-", 0) != 0 || !entry.is_directory()) continue;
    const std::size_t dash = name.rfind('-');
    char* end = nullptr;
    const long pid = std::strtol(name.c_str() + dash + 1, &end, 10);
    if (dash <= 4 || *end != '\0' || ProcessAlive(pid)) continue;
    if (keep_checkpoints && fs::exists(entry.path() / kCheckpointFileName, ec)) continue;
    fs::remove_all(entry.path(), ec);
    if (!ec) ++removed;
  }
  return removed;
}

// results/<experiment> must be a folder this process can create files in; checked once before
// any run starts, so a --results that is a file or read-only fails in one line, not per run.
void CheckWritableFolder(const fs::path& results, const std::string& experiment) {
  std::error_code ec;
  if (fs::exists(results, ec) && !fs::is_directory(results, ec))
    throw Error("--results '" + results.string() + "' is not a folder");
  const fs::path dir = results / experiment;
  if (fs::exists(dir, ec) && !fs::is_directory(dir, ec))
    throw Error("--results: '" + dir.string() + "' is not a folder");
  fs::create_directories(dir, ec);
  if (ec)
    throw Error("--results '" + results.string() + "': cannot create " + dir.string() + ": " +
                ec.message());
  const fs::path probe = dir / (".write-probe-" + std::to_string(getpid()));
  const int fd = ::open(probe.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0)
    throw Error("--results '" + results.string() + "': cannot write into " + dir.string() + ": " +
                std::strerror(errno));
  ::close(fd);
  ::unlink(probe.c_str());
}

// "12.3 s", "4 min 05 s", "2 h 03 min".
std::string FormatSeconds(double t) {
  char buf[48];
  if (!(t >= 0.0)) t = 0.0;
  if (t < 60.0) {
    std::snprintf(buf, sizeof buf, "%.1f s", t);
  } else if (t < 3600.0) {
    const long s = std::lround(t);
    std::snprintf(buf, sizeof buf, "%ld min %02ld s", s / 60, s % 60);
  } else {
    const long m = std::lround(t / 60.0);
    std::snprintf(buf, sizeof buf, "%ld h %02ld min", m / 60, m % 60);
  }
  return buf;
}

// The figure a finished run is judged by, for its progress line: " final_mean_return=497.3".
std::string KeyFigure(const nlohmann::json& summary) {
  for (const char* key : {"final_mean_return", "average_reward"}) {
    if (summary.contains(key) && summary[key].is_number()) {
      char buf[64];
      std::snprintf(buf, sizeof buf, " %s=%.4g", key, summary[key].get<double>());
      return buf;
    }
  }
  return "";
}

// A run's lock: results/<experiment>/.lock-<run-id> holding the owner's pid. It is published
// whole: the pid is written to .lock-<run-id>.new-<pid> first and hard-linked to the lock name
// (link(2) fails if the name exists), so no process ever reads a lock without its pid. (Created
// empty with O_EXCL and filled afterwards, a concurrent sweep read the empty lock as a dead
// owner's, took it over, and both ran the run: Runner.TwoSweepsOnOneFolderRunEveryRunOnce failed
// 2 times in 40.) A lock of a dead process is taken over; a live one means the run is in
// progress elsewhere (another sweep on the same folder). Locks are per process: one sweep per
// process.
class RunLock {
 public:
  RunLock(const fs::path& exp_dir, const std::string& run_id)
      : path_(exp_dir / (".lock-" + run_id)) {
    std::error_code ec;
    fs::create_directories(exp_dir, ec);
    const std::string pid = std::to_string(::getpid()) + "\n";
    const std::string mine = path_.string() + ".new-" + std::to_string(::getpid());
    for (int attempt = 0; attempt < 2 && !held_; ++attempt) {
      const int fd = ::open(mine.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      if (fd < 0) return;
      const bool written = ::write(fd, pid.data(), pid.size()) == static_cast<ssize_t>(pid.size());
      const bool closed = ::close(fd) == 0;
      const bool linked = written && closed && ::link(mine.c_str(), path_.c_str()) == 0;
      const int err = errno;
      ::unlink(mine.c_str());
      if (linked) {
        held_ = true;
        return;
      }
      if (!written || !closed || err != EEXIST) return;
      std::ifstream in(path_);
      long owner = 0;
      in >> owner;
      if (ProcessAlive(owner) && owner != ::getpid()) {
        owner_ = owner;
        return;
      }
      fs::remove(path_, ec);  // stale: its process is gone
    }
  }
  ~RunLock() {
    if (held_) {
      std::error_code ec;
      fs::remove(path_, ec);
    }
  }
  RunLock(const RunLock&) = delete;
  RunLock& operator=(const RunLock&) = delete;
  bool held() const { return held_; }
  long owner() const { return owner_; }

 private:
  fs::path path_;
  bool held_ = false;
  long owner_ = 0;
};

// dotted path -> value text of every leaf (arrays as their TOML text).
void FlattenText(const toml::table& t, const std::string& prefix,
                 std::map<std::string, std::string>& out) {
  for (const auto& [k, v] : t) {
    const std::string path =
        prefix.empty() ? std::string(k.str()) : prefix + "." + std::string(k.str());
    if (const toml::table* sub = v.as_table()) {
      FlattenText(*sub, path, out);
    } else {
      out[path] = FormatScalar(v);
    }
  }
}

}  // namespace

std::vector<std::string> ChangedKeys(const toml::table& before, const toml::table& after) {
  std::map<std::string, std::string> a, b;
  FlattenText(before, "", a);
  FlattenText(after, "", b);
  std::vector<std::string> changed;
  for (const auto& [k, v] : a) {
    const auto it = b.find(k);
    if (it == b.end())
      changed.push_back(k + " (was " + v + ", now absent)");
    else if (it->second != v)
      changed.push_back(k + " (was " + v + ", now " + it->second + ")");
  }
  for (const auto& [k, v] : b)
    if (!a.count(k)) changed.push_back(k + " (new, " + v + ")");
  return changed;
}

std::string FormatToml(const toml::table& table) {
  std::ostringstream os;
  FormatTable(table, "", os);
  return os.str();
}

std::vector<RunSpec> ExpandRuns(const toml::table& config, const ExperimentDriver& driver,
                                const std::vector<std::string>& overrides, Shard shard) {
  if (shard.count < 1 || shard.index < 0 || shard.index >= shard.count)
    throw Error("--shard = " + std::to_string(shard.index) + "/" + std::to_string(shard.count) +
                ": expected i/N with 0 <= i < N");
  toml::table base = config;
  std::vector<std::string> overridden;
  for (const std::string& o : overrides) {
    const auto eq = o.find('=');
    if (eq == std::string::npos || eq == 0)
      throw Error("--set '" + o + "': expected key=value (a TOML value, e.g. schedule.c=0.3)");
    toml::table parsed;
    try {
      parsed = toml::parse("v = " + o.substr(eq + 1));
    } catch (const toml::parse_error& e) {
      const std::string key = o.substr(0, eq), value = o.substr(eq + 1);
      // A bare word (env.backend=box2d) is almost always a string that lost its quotes.
      const bool bare_word =
          !value.empty() && std::isalpha(static_cast<unsigned char>(value[0])) &&
          value.find_first_not_of(
              "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_.+-") ==
              std::string::npos;
      throw Error("--set '" + Excerpt(o) + "': the value is not a TOML value (" +
                  std::string(e.description()) + ")" +
                  (bare_word
                       ? "; a string must be quoted in TOML: --set '" + key + "=\"" + value + "\"'"
                       : std::string()));
    }
    // `seed` is short for experiment.seed, as in [sweep].
    SetPath(base, o.substr(0, eq) == "seed" ? "experiment.seed" : o.substr(0, eq),
            *parsed.get("v"));
    overridden.push_back(o.substr(0, eq) == "seed" ? "experiment.seed" : o.substr(0, eq));
  }
  // The sweep's keys (sorted: toml::table iterates in key order) and their value lists.
  std::vector<std::pair<std::string, std::vector<const toml::node*>>> axes;
  toml::table sweep;
  if (const toml::node* s = base.get("sweep")) {
    if (!s->is_table()) throw Error("config: [sweep] must be a table of key = [values]");
    sweep = *s->as_table();
    base.erase("sweep");
  }
  for (const auto& [key, node] : sweep) {
    // A key fixed with --set is not swept.
    const std::string full = key.str() == "seed" ? "experiment.seed" : std::string(key.str());
    if (std::find(overridden.begin(), overridden.end(), full) != overridden.end()) continue;
    const toml::array* values = node.as_array();
    if (values == nullptr || values->empty())
      throw Error("config: sweep." + std::string(key.str()) + " must be a non-empty list");
    std::vector<const toml::node*> list;
    std::vector<std::string> seen;
    for (const toml::node& v : *values) {
      const std::string text = FormatScalar(v);
      if (std::find(seen.begin(), seen.end(), text) != seen.end())
        throw Error("config: sweep." + std::string(key.str()) + " lists " + text +
                    " twice (every value names one run folder)");
      seen.push_back(text);
      list.push_back(&v);
    }
    axes.emplace_back(std::string(key.str()), std::move(list));
  }
  std::vector<RunSpec> runs;
  // The product of the list lengths, refused above kMaxRuns before anything is expanded.
  std::size_t total = 1;
  for (const auto& [key, list] : axes) {
    total *= list.size();
    if (total > kMaxRuns)
      throw Error("config: [sweep] has more than " + std::to_string(kMaxRuns) +
                  " runs (the product of its list lengths); split it into several configs");
  }
  // Run j belongs to shard j mod N: this shard keeps ceil((total - index) / N) of them.
  const std::size_t count = static_cast<std::size_t>(shard.count);
  const std::size_t index = static_cast<std::size_t>(shard.index);
  const std::size_t kept = total > index ? (total - index + count - 1) / count : 0;
  if (kept > kMaxShardRuns)
    throw Error("config: [sweep] has " + std::to_string(total) +
                " runs; one process runs at most " + std::to_string(kMaxShardRuns) +
                " (kMaxShardRuns): run it in shards, --shard i/" +
                std::to_string((total + kMaxShardRuns - 1) / kMaxShardRuns) + " or more");
  runs.reserve(kept);
  std::vector<std::size_t> idx(axes.size(), 0);
  for (std::size_t j = 0;; ++j) {
    toml::table cfg = base;
    nlohmann::json params = nlohmann::json::object();
    std::string id;
    for (std::size_t a = 0; a < axes.size(); ++a) {
      const std::string& key = axes[a].first;
      const toml::node& value = *axes[a].second[idx[a]];
      SetPath(cfg, key == "seed" ? "experiment.seed" : key, value);
      const std::string name = ParamName(key);
      params[name] = ToJson(value);
      if (!id.empty()) id += "_";
      id += name + "-" + ValueText(params[name]);
    }
    RunSpec run;
    run.config = driver.resolve(cfg);
    run.experiment = GetString(run.config, "experiment", "name");
    run.seed =
        static_cast<std::uint64_t>(run.config["experiment"]["seed"].value_or<std::int64_t>(0));
    if (!params.contains("seed")) {
      params["seed"] = run.seed;
      id += (id.empty() ? "" : "_") + std::string("seed-") + std::to_string(run.seed);
    }
    run.params = params;
    run.run_id = SafeId(id);
    if (j % count == index) runs.push_back(std::move(run));
    // Odometer over the axes, last axis fastest.
    std::size_t a = axes.size();
    while (a > 0) {
      --a;
      if (++idx[a] < axes[a].second.size()) break;
      idx[a] = 0;
      if (a == 0) return runs;
    }
    if (axes.empty()) return runs;
  }
}

toml::table ParseConfig(std::string_view text, const std::string& source) {
  try {
    return toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    throw Error("config '" + source + "':" + std::to_string(e.source().begin.line) + ": " +
                Excerpt(e.description(), 200));
  }
}

toml::table LoadConfig(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw Error("config '" + path + "': no such file");
  if (!fs::is_regular_file(path, ec)) throw Error("config '" + path + "': not a regular file");
  return ParseConfig(base::ReadInputFile(path, "config"), path);
}

namespace {
// A summary.json of an earlier run (bounded in size and nesting: the folder may hold anything).
nlohmann::json ReadJsonFile(const fs::path& path) {
  const std::string text = base::ReadInputFile(path.string(), "summary");
  base::CheckJsonDepth(text, path.string());
  return nlohmann::json::parse(text);
}
}  // namespace

Shard ParseShard(const std::string& text) {
  Shard s;
  const auto slash = text.find('/');
  auto bad = [&] {
    return Error("--shard = '" + text + "': expected i/N with 0 <= i < N (e.g. 0/4)");
  };
  if (slash == std::string::npos) throw bad();
  try {
    std::size_t p1 = 0, p2 = 0;
    s.index = std::stoi(text.substr(0, slash), &p1);
    s.count = std::stoi(text.substr(slash + 1), &p2);
    if (p1 != slash || p2 != text.size() - slash - 1) throw bad();
  } catch (const std::logic_error&) {
    throw bad();
  }
  if (s.count < 1 || s.index < 0 || s.index >= s.count) throw bad();
  return s;
}

SweepResult RunSweep(const std::vector<RunSpec>& runs, const ExperimentDriver& driver,
                     const SweepOptions& options) {
  if (options.jobs < 1) throw Error(FieldValue("--jobs", options.jobs) + ": must be >= 1");
  if (options.threads_per_run < 1)
    throw Error(FieldValue("--threads", options.threads_per_run) + ": must be >= 1");
  SweepResult result;
  std::vector<const RunSpec*> mine;
  for (std::size_t j = 0; j < runs.size(); ++j)
    if (static_cast<int>(j % options.shard.count) == options.shard.index) mine.push_back(&runs[j]);
  result.total = static_cast<int>(mine.size());
  result.summaries.resize(mine.size());

  std::set<std::string> experiments;
  for (const RunSpec* r : mine) experiments.insert(r->experiment);
  // The results folder must be a folder we can write into: said once, before any run starts.
  for (const std::string& e : experiments) CheckWritableFolder(options.results, e);
  // Temporary folders of killed runs (dead processes) are removed first, and said so.
  {
    for (const std::string& e : experiments) {
      const int removed = RemoveStaleTemporaries(options.results / e, options.resume);
      if (removed > 0)
        std::cerr << "[" << options.label << "] removed " << removed
                  << " temporary folder(s) of killed runs in " << (options.results / e).string()
                  << "\n";
    }
  }
  // A complete run folder counts as done only if its resolved config is this run's; one whose
  // config differs (an edited file, a --set) is refused, naming the keys, unless rerun_changed.
  std::vector<std::size_t> todo;
  std::string changed_report;
  int changed_runs = 0;
  for (std::size_t j = 0; j < mine.size(); ++j) {
    const fs::path dir = options.results / mine[j]->experiment / mine[j]->run_id;
    const fs::path summary = dir / "summary.json";
    if (fs::exists(summary)) {
      try {
        nlohmann::json s = ReadJsonFile(summary);
        if (s.value("status", "") == "complete") {
          std::vector<std::string> changed;
          try {
            changed =
                ChangedKeys(toml::parse_file((dir / "config.toml").string()), mine[j]->config);
          } catch (const toml::parse_error&) {
            changed = {"config.toml (unreadable)"};
          }
          if (changed.empty()) {
            result.summaries[j] = std::move(s);
            ++result.skipped;
            continue;
          }
          if (!options.rerun_changed) {
            if (++changed_runs <= 3) {
              changed_report += "\n  " + dir.string() + ": ";
              for (std::size_t c = 0; c < changed.size() && c < 4; ++c)
                changed_report += (c ? ", " : "") + changed[c];
              if (changed.size() > 4) changed_report += ", ...";
            }
            continue;
          }
        }
      } catch (const std::exception&) {
        // An unreadable summary (bad JSON, too large, too deeply nested) is redone.
      }
    }
    todo.push_back(j);
  }
  // What the runs read from disk (a demonstrations file) is checked before the first starts: a
  // missing file is refused here instead of leaving a failed run folder per run.
  if (driver.preflight)
    for (const std::size_t j : todo) driver.preflight(mine[j]->config);
  if (changed_runs > 0) {
    throw Error(std::to_string(changed_runs) +
                " complete run folder(s) hold results of a different config:" + changed_report +
                (changed_runs > 3 ? "\n  ..." : "") +
                "\nrerun them with --rerun-changed, or write to another --results folder");
  }

  const bool tty = options.progress && isatty(STDERR_FILENO);
  const bool log_lines = options.progress && !tty;
  std::mutex mutex;
  int running = 0, executed = 0;  // executed: runs this process finished (for the ETA)
  const auto start = std::chrono::steady_clock::now();
  auto elapsed = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  // Remaining runs at this process's pace so far; "?" before the first run finishes.
  auto eta = [&] {
    const int left = result.total - (result.completed + result.failed + result.skipped +
                                     result.in_progress_elsewhere);
    if (left <= 0) return std::string("0 s");
    if (executed == 0) return std::string("?");
    return FormatSeconds(elapsed() / executed * left);
  };
  auto progress = [&] {
    if (!tty) return;
    std::fprintf(stderr, "\r[%s] %d/%d done (%d skipped, %d failed), %d running, %s, ETA %s   ",
                 options.label.c_str(), result.completed + result.failed + result.skipped,
                 result.total, result.skipped, result.failed, running,
                 FormatSeconds(elapsed()).c_str(), eta().c_str());
    std::fflush(stderr);
  };
  // Without a terminal: one line per finished run (callers hold the mutex).
  auto log_finished = [&](const std::string& run_id, const nlohmann::json& summary) {
    if (!log_lines) return;
    const std::string status = summary.value("status", "?");
    std::string line = "[" + options.label + "] " +
                       std::to_string(result.completed + result.failed + result.skipped) + "/" +
                       std::to_string(result.total) + " " + run_id + " " + status;
    if (status == "complete") {
      line += KeyFigure(summary);
    } else {
      line += ": " + Excerpt(summary.value("message", ""), 200);
    }
    line += ", " + FormatSeconds(summary.value("wall_seconds", 0.0)) + ", elapsed " +
            FormatSeconds(elapsed()) + ", ETA " + eta();
    std::fprintf(stderr, "%s\n", line.c_str());
    std::fflush(stderr);
  };
  std::atomic<std::size_t> next{0};
  auto worker = [&] {
    // Every run of the sweep with threads_per_run threads: the worker's override of the
    // process-wide count (base/threads.hpp), restored when it returns.
    const base::ThreadsOverride threads(options.threads_per_run);
    for (;;) {
      const std::size_t k = next.fetch_add(1);
      if (k >= todo.size()) return;
      const RunSpec& run = *mine[todo[k]];
      {
        std::lock_guard lock(mutex);
        ++running;
        progress();
      }
      const fs::path exp_dir = options.results / run.experiment;
      const fs::path final_dir = exp_dir / run.run_id;
      const RunLock run_lock(exp_dir, run.run_id);
      // Another sweep may have finished this run since the scan above: then it is done.
      if (run_lock.held()) {
        const fs::path done = final_dir / "summary.json";
        std::error_code ec;
        if (fs::exists(done, ec)) {
          try {
            nlohmann::json s = ReadJsonFile(done);
            if (s.value("status", "") == "complete" &&
                ChangedKeys(toml::parse_file((final_dir / "config.toml").string()), run.config)
                    .empty()) {
              std::lock_guard lock(mutex);
              --running;
              ++result.skipped;
              result.summaries[todo[k]] = std::move(s);
              progress();
              continue;
            }
          } catch (const std::exception&) {
            // Unreadable: redone below.
          }
        }
      }
      if (!run_lock.held()) {
        std::lock_guard lock(mutex);
        --running;
        ++result.in_progress_elsewhere;
        // Its summary stays null: the table reports only what this sweep knows.
        std::cerr << "[" << options.label << "] run " << run.run_id << ": in progress by process "
                  << run_lock.owner() << ", skipped\n";
        progress();
        continue;
      }
      const fs::path tmp = exp_dir / (".tmp-" + run.run_id + "-" + std::to_string(getpid()));
      nlohmann::json summary;
      const auto t0 = std::chrono::steady_clock::now();
      try {
        fs::remove_all(tmp);
        // --resume: the temporary folder a killed process left with a checkpoint becomes this
        // run's (its execute continues from the checkpoint); the newest checkpoint if several.
        fs::path adopt;
        if (options.resume) {
          fs::file_time_type newest{};
          std::error_code ec;
          const std::string prefix = ".tmp-" + run.run_id + "-";
          for (const auto& entry : fs::directory_iterator(exp_dir, ec)) {
            const std::string name = entry.path().filename().string();
            if (name.rfind(prefix, 0) != 0 || name.find('-', prefix.size()) != std::string::npos)
              continue;
            const long owner = TemporaryOwner(name);
            const fs::path cp = entry.path() / kCheckpointFileName;
            if (owner <= 0 || ProcessAlive(owner) || !fs::is_regular_file(cp, ec)) continue;
            const fs::file_time_type t = fs::last_write_time(cp, ec);
            if (adopt.empty() || t > newest) {
              adopt = entry.path();
              newest = t;
            }
          }
        }
        if (!adopt.empty()) {
          fs::rename(adopt, tmp);
          // What the killed process was writing when it died (base::WriteFileAtomically's
          // PATH.tmp-<pid> siblings) is dropped.
          std::error_code ec;
          std::vector<fs::path> partial;
          for (const auto& entry : fs::directory_iterator(tmp, ec))
            if (entry.path().filename().string().find(".tmp-") != std::string::npos)
              partial.push_back(entry.path());
          for (const fs::path& p : partial) fs::remove_all(p, ec);
          std::lock_guard lock(mutex);
          std::cerr << "[" << options.label << "] run " << run.run_id
                    << ": resuming from the checkpoint of a killed process ("
                    << adopt.filename().string() << ")\n";
        }
        fs::create_directories(tmp);
        WriteTextAtomically(tmp / "config.toml", FormatToml(run.config));
        summary = driver.execute(run.config, tmp);
        summary["status"] = "complete";
      } catch (const std::exception& e) {
        summary = nlohmann::json::object();
        summary["status"] = "failed";
        summary["message"] = e.what();
      }
      {
        std::error_code ec;  // a finished (or failed) run publishes no checkpoint
        fs::remove(tmp / kCheckpointFileName, ec);
      }
      summary["kind"] = driver.kind;
      summary["experiment"] = run.experiment;
      summary["run_id"] = run.run_id;
      summary["seed"] = run.seed;
      summary["params"] = run.params;
      summary["wall_seconds"] =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      summary["git_commit"] = GitCommit();
      summary["version"] = RKHS_VERSION;
      summary["finished_at"] = Now();
      bool ok = summary["status"] == "complete";
      try {
        fs::create_directories(tmp);
        WriteTextAtomically(tmp / "summary.json", summary.dump(2) + "\n");
        fs::remove_all(final_dir);  // a failed earlier attempt
        fs::rename(tmp, final_dir);
      } catch (const std::exception& e) {
        summary["status"] = "failed";
        summary["message"] = std::string("cannot write the run folder: ") + e.what();
        ok = false;
      }
      std::lock_guard lock(mutex);
      --running;
      result.summaries[todo[k]] = summary;
      (ok ? result.completed : result.failed) += 1;
      ++executed;
      log_finished(run.run_id, summary);
      progress();
    }
  };
  const int workers = std::max(1, std::min<int>(options.jobs, static_cast<int>(todo.size())));
  if (workers == 1) {
    worker();
  } else {
    std::vector<std::thread> pool;
    for (int w = 0; w < workers; ++w) pool.emplace_back(worker);
    for (auto& t : pool) t.join();
  }
  if (tty) std::fprintf(stderr, "\n");
  return result;
}

namespace {
std::string MeanStd(const std::vector<double>& v, const char* format) {
  if (v.empty()) return "-";
  double mean = 0, sd = 0;
  for (double x : v) mean += x;
  mean /= static_cast<double>(v.size());
  for (double x : v) sd += (x - mean) * (x - mean);
  if (v.size() > 1) sd = std::sqrt(sd / static_cast<double>(v.size() - 1));
  char buf[64];
  std::snprintf(buf, sizeof buf, format, mean, sd);
  return buf;
}
}  // namespace

std::string SummaryTable(const std::vector<nlohmann::json>& summaries) {
  struct Group {
    std::vector<double> finals, steps, stays, walls, rewards, optimal, solved_steps;
    int runs = 0, failed = 0, reached = 0;
    // Evaluation-based (Gymnasium's criterion): runs where it applies (stays_solved is a
    // boolean, not null), of which solved and staying solved.
    int judged = 0, solved = 0, stayed = 0;
  };
  // Groups in the order of their first run (the sweep's order: values as listed in the config).
  std::vector<std::pair<std::string, Group>> groups;
  std::map<std::string, std::size_t> group_index;
  bool bandit = false;
  for (const auto& s : summaries) {
    if (s.is_null()) continue;
    nlohmann::json p = s.value("params", nlohmann::json::object());
    p.erase("seed");
    std::string key;
    for (const auto& [k, v] : p.items()) key += (key.empty() ? "" : " ") + k + "=" + ValueText(v);
    if (key.empty()) key = "(single setting)";
    auto [slot, inserted] = group_index.emplace(key, groups.size());
    if (inserted) groups.emplace_back(key, Group{});
    Group& g = groups[slot->second].second;
    ++g.runs;
    if (s.value("status", "") != "complete") {
      ++g.failed;
      continue;
    }
    auto number = [&](const char* field, std::vector<double>& into) {
      if (s.contains(field) && s[field].is_number()) into.push_back(s[field].get<double>());
    };
    number("final_mean_return", g.finals);
    number("average_reward", g.rewards);
    number("optimal_action_fraction", g.optimal);
    number("steps_batch_stays", g.stays);
    number("wall_seconds_to_threshold", g.walls);
    if (s.contains("stays_solved") && s["stays_solved"].is_boolean()) {
      ++g.judged;
      if (s.contains("steps_to_solved") && s["steps_to_solved"].is_number()) {
        ++g.solved;
        g.solved_steps.push_back(s["steps_to_solved"].get<double>());
      }
      if (s["stays_solved"].get<bool>()) ++g.stayed;
    }
    if (s.contains("optimal_action_fraction")) bandit = true;
    if (s.contains("steps_to_threshold") && s["steps_to_threshold"].is_number()) {
      g.steps.push_back(s["steps_to_threshold"].get<double>());
      ++g.reached;
    }
  }
  std::ostringstream os;
  char line[512];
  if (bandit) {
    std::snprintf(line, sizeof line, "%-40s %5s %24s %26s\n", "setting", "runs",
                  "average reward mean+-std", "optimal-arm pulls mean+-std");
  } else {
    // Per-batch training means first (reached / median steps / batch stays / wall), then the
    // evaluation-based figures (solved / median steps to solved / stays solved).
    std::snprintf(line, sizeof line, "%-40s %5s %22s %10s %13s %13s %9s | %8s %15s %12s\n",
                  "setting", "runs", "final return mean+-std", "reached", "median steps",
                  "batch stays", "wall to threshold [s]", "solved", "median to solved",
                  "stays solved");
  }
  os << line;
  for (auto& [key, g] : groups) {
    const std::string failed = g.failed ? " (" + std::to_string(g.failed) + " failed)" : "";
    if (bandit) {
      std::snprintf(line, sizeof line, "%-40s %5d %24s %26s%s\n", key.c_str(), g.runs,
                    MeanStd(g.rewards, "%.3f +- %.3f").c_str(),
                    MeanStd(g.optimal, "%.3f +- %.3f").c_str(), failed.c_str());
      os << line;
      continue;
    }
    // Medians over the runs that reached the threshold / stayed above it (count in brackets).
    auto median_of = [](std::vector<double> v) {
      std::sort(v.begin(), v.end());
      const std::size_t m = v.size();
      return m % 2 ? v[m / 2] : 0.5 * (v[m / 2 - 1] + v[m / 2]);
    };
    auto median = [&](const std::vector<double>& v) -> std::string {
      if (v.empty()) return "-";
      return std::to_string(static_cast<long long>(median_of(v))) + " (" +
             std::to_string(v.size()) + ")";
    };
    char wall[32] = "-";
    if (!g.walls.empty()) std::snprintf(wall, sizeof wall, "%.2f", median_of(g.walls));
    // The evaluation columns count over the runs the criterion applies to ("-" for none).
    auto of_judged = [&](int count) -> std::string {
      if (g.judged == 0) return "-";
      return std::to_string(count) + "/" + std::to_string(g.judged);
    };
    std::snprintf(line, sizeof line, "%-40s %5d %22s %4d/%-5d %13s %13s %9s | %8s %15s %12s%s\n",
                  key.c_str(), g.runs, MeanStd(g.finals, "%.1f +- %.1f").c_str(), g.reached, g.runs,
                  median(g.steps).c_str(), median(g.stays).c_str(), wall,
                  of_judged(g.solved).c_str(), median(g.solved_steps).c_str(),
                  of_judged(g.stayed).c_str(), failed.c_str());
    os << line;
  }
  return os.str();
}

nlohmann::json ToJson(const rl::SummaryValue& v) {
  return std::visit(
      [](const auto& x) -> nlohmann::json {
        using T = std::decay_t<decltype(x)>;
        if constexpr (std::is_same_v<T, std::monostate>) {
          return nullptr;
        } else {
          return x;
        }
      },
      v);
}

nlohmann::json TrainingSummaryJson(const rl::TrainingSummary& s, std::size_t iterations) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& [key, value] : rl::TrainingSummaryFields(s, iterations)) j[key] = ToJson(value);
  return j;
}

std::string GitCommit() {
  static const std::string commit = [] {
    std::string out =
        base::ProgramOutput({"git", "-C", SourceDir(), "rev-parse", "HEAD"}, 128).value_or("");
    while (!out.empty() && (out.back() == '\n' || out.back() == '\r')) out.pop_back();
    return out.empty() ? std::string("unknown") : out;
  }();
  return commit;
}

std::string FindPlotPython() {
  std::vector<std::string> candidates;
  if (const char* env = std::getenv("RKHS_PYTHON")) candidates.emplace_back(env);
  candidates.emplace_back("python3");
  candidates.emplace_back("/usr/bin/python3");
  for (const auto& c : candidates) {
    // An argument vector, never a shell line: $RKHS_PYTHON is a program name, not a command.
    if (!c.empty() &&
        base::RunProgram({c, "-c", "import matplotlib"}, base::ChildOutput::kDiscard) == 0)
      return c;
  }
  throw Error(
      "plot: no Python interpreter imports matplotlib (tried $RKHS_PYTHON, python3, "
      "/usr/bin/python3); install it with: apt-get install python3-matplotlib");
}

}  // namespace rkhs::experiments
