// Command-line flags for every executable (the `poise` subcommands, the service processes, the IK
// server): a small parser whose errors name the flag, flags that stand for config keys, and the one
// place that turns a Status into an exit code (2 = bad input). No I/O besides fail().
#pragma once

#include <map>
#include <utility>
#include <string>
#include <vector>

#include "common/status.h"

namespace poise::cli {

inline constexpr int kExitOk = 0;
inline constexpr int kExitBadInput = 2;
inline constexpr int kExitFailure = 1;
inline constexpr int kExitChildFailed = 3;  // `poise train`: a process it started died or never came up

class Flags {
 public:
  // `repeated` flags may appear several times and take one value each; `switches` take none.
  Flags(std::vector<std::string> valued, std::vector<std::string> repeated, std::vector<std::string> switches);
  Status parse(int argc, char** argv, int first);
  bool has(const std::string& f) const { return values_.count(f) || switch_set_.count(f); }
  std::string get(const std::string& f, const std::string& fallback = "") const;
  const std::vector<std::string>& all(const std::string& f) const;
  Result<double> getDouble(const std::string& f, double fallback) const;
  Result<int> getInt(const std::string& f, int fallback) const;
  // getInt, and the value must lie in [lo, hi]; the error names the flag and the range.
  Result<int> getIntInRange(const std::string& f, int lo, int hi, int fallback) const;
  const std::vector<std::string>& positional() const { return positional_; }
  // "key=value" for each flag of `aliases` ({flag, config key}) that was given, in the order of
  // `aliases`; a process appends its --set values after these, so an explicit --set wins.
  std::vector<std::string> configAssignments(const std::vector<std::pair<std::string, std::string>>& aliases) const;

 private:
  std::vector<std::string> valued_, repeated_, switches_;
  std::map<std::string, std::vector<std::string>> values_;
  std::map<std::string, bool> switch_set_;
  std::vector<std::string> positional_;
};

// A service process's command line: `plain` valued flags, flags that stand for config keys
// ({flag, key}), and repeated --set key=value. `assignments` holds the aliases given (in the order
// of `aliases`) and then the --set values, so an explicit --set wins. Positional arguments are
// rejected.
struct ProcessFlags {
  Flags flags;
  std::vector<std::string> assignments;
};
Result<ProcessFlags> parseProcessFlags(int argc, char** argv, std::vector<std::string> plain,
                                       const std::vector<std::pair<std::string, std::string>>& aliases);

// True when argv[first..] asks for help (--help or -h).
bool wantsHelp(int argc, char** argv, int first = 1);

// The training processes' preset flag: --preset NAME|FILE or its synonym --config FILE (both
// given is an error naming them). A bare NAME means configs/NAME.yaml; "" when neither is given.
Result<std::string> presetFlag(const Flags& flags);

// A service process's bad command line: "PROGRAM: error: MESSAGE" and where the flags are
// listed, on stderr; returns exit code 2 (bad input).
int processUsageError(const char* program, const std::string& message);

// `flag X Y Z` (three finite numbers, e.g. a goal in W), pulled out of argv[first..] before the
// generic parser sees it, since the values may be negative. `rest` receives argv[0..first) and
// every other argument, for Flags::parse. Errors name the flag ("--goal: given twice",
// "--goal Y: 'a' is not a number").
struct TripleFlag {
  bool given = false;
  double v[3] = {0.0, 0.0, 0.0};
};
Result<TripleFlag> takeTripleFlag(int argc, char** argv, int first, const std::string& flag, std::vector<char*>* rest);

// Parses a finite double; the error names `field`.
Result<double> parseFinite(const std::string& field, const std::string& text);

// Prints "poise <cmd>: error: <message>" on stderr and returns the exit code for the status.
int fail(const std::string& cmd, const Status& st);

}  // namespace poise::cli
