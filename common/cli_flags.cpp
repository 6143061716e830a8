#include "common/cli_flags.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace poise::cli {
namespace {
bool contains(const std::vector<std::string>& v, const std::string& s) { return std::find(v.begin(), v.end(), s) != v.end(); }
}  // namespace

Flags::Flags(std::vector<std::string> valued, std::vector<std::string> repeated, std::vector<std::string> switches)
    : valued_(std::move(valued)), repeated_(std::move(repeated)), switches_(std::move(switches)) {}

Status Flags::parse(int argc, char** argv, int first) {
  for (int i = first; i < argc; ++i) {
    std::string a = argv[i];
    if (a.rfind("--", 0) != 0) {
      positional_.push_back(a);
      continue;
    }
    std::string value;
    bool inline_value = false;
    if (const size_t eq = a.find('='); eq != std::string::npos && !contains(repeated_, a.substr(0, eq))) {
      value = a.substr(eq + 1);
      a = a.substr(0, eq);
      inline_value = true;
    }
    if (contains(switches_, a)) {
      if (inline_value) return invalidArgument(a + ": takes no value");
      switch_set_[a] = true;
    } else if (contains(valued_, a) || contains(repeated_, a)) {
      if (!inline_value) {
        if (i + 1 >= argc) return invalidArgument(a + ": missing value");
        value = argv[++i];
      }
      if (contains(valued_, a) && values_.count(a)) return invalidArgument(a + ": given twice");
      values_[a].push_back(value);
    } else {
      return invalidArgument(a + ": unknown flag");
    }
  }
  return Status::Ok();
}

std::string Flags::get(const std::string& f, const std::string& fallback) const {
  auto it = values_.find(f);
  return it == values_.end() ? fallback : it->second.front();
}

const std::vector<std::string>& Flags::all(const std::string& f) const {
  static const std::vector<std::string> kEmpty;
  auto it = values_.find(f);
  return it == values_.end() ? kEmpty : it->second;
}

std::vector<std::string> Flags::configAssignments(const std::vector<std::pair<std::string, std::string>>& aliases) const {
  std::vector<std::string> out;
  for (const auto& [flag, key] : aliases)
    if (values_.count(flag)) out.push_back(key + "=" + get(flag));
  return out;
}

Result<ProcessFlags> parseProcessFlags(int argc, char** argv, std::vector<std::string> plain,
                                       const std::vector<std::pair<std::string, std::string>>& aliases) {
  for (const auto& a : aliases) plain.push_back(a.first);
  ProcessFlags out{Flags(std::move(plain), {"--set"}, {}), {}};
  POISE_RETURN_IF_ERROR(out.flags.parse(argc, argv, 1));
  if (!out.flags.positional().empty()) return invalidArgument("unexpected argument " + out.flags.positional().front());
  out.assignments = out.flags.configAssignments(aliases);
  for (const std::string& o : out.flags.all("--set")) out.assignments.push_back(o);
  return out;
}

bool wantsHelp(int argc, char** argv, int first) {
  for (int i = first; i < argc; ++i)
    if (std::string(argv[i]) == "--help" || std::string(argv[i]) == "-h") return true;
  return false;
}

Result<std::string> presetFlag(const Flags& flags) {
  if (flags.has("--preset") && flags.has("--config"))
    return invalidArgument("--preset and --config: the same setting (a preset), given twice");
  const std::string p = flags.has("--preset") ? flags.get("--preset") : flags.get("--config");
  if (!p.empty() && p.find('/') == std::string::npos && p.find(".yaml") == std::string::npos) return "configs/" + p + ".yaml";
  return p;
}

int processUsageError(const char* program, const std::string& message) {
  std::fprintf(stderr, "%s: error: %s\n(%s --help lists the flags)\n", program, message.c_str(), program);
  return kExitBadInput;
}

Result<double> parseFinite(const std::string& field, const std::string& text) {
  char* end = nullptr;
  errno = 0;
  const double d = std::strtod(text.c_str(), &end);
  if (text.empty() || *end != '\0' || errno == ERANGE || !std::isfinite(d))
    return invalidArgument(field + ": expected a finite number, got '" + text + "'");
  return d;
}

Result<double> Flags::getDouble(const std::string& f, double fallback) const {
  if (!values_.count(f)) return fallback;
  return parseFinite(f, get(f));
}

Result<int> Flags::getInt(const std::string& f, int fallback) const {
  if (!values_.count(f)) return fallback;
  const std::string v = get(f);
  char* end = nullptr;
  errno = 0;
  const long x = std::strtol(v.c_str(), &end, 10);
  if (v.empty() || *end != '\0' || errno == ERANGE || x < -2147483647L || x > 2147483647L)
    return invalidArgument(f + ": expected an integer, got '" + v + "'");
  return static_cast<int>(x);
}

Result<int> Flags::getIntInRange(const std::string& f, int lo, int hi, int fallback) const {
  auto v = getInt(f, fallback);
  if (!v.ok() || !values_.count(f) || (*v >= lo && *v <= hi)) return v;
  return invalidArgument(f + ": expected an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], got '" + get(f) + "'");
}

int fail(const std::string& cmd, const Status& st) {
  std::fprintf(stderr, "poise %s: error: %s\n", cmd.c_str(), st.message().c_str());
  return st.code() == StatusCode::kInternal ? kExitFailure : kExitBadInput;
}

Result<TripleFlag> takeTripleFlag(int argc, char** argv, int first, const std::string& flag, std::vector<char*>* rest) {
  TripleFlag out;
  rest->assign(argv, argv + std::min(first, argc));
  for (int i = first; i < argc; ++i) {
    if (flag != argv[i]) {
      rest->push_back(argv[i]);
      continue;
    }
    if (out.given) return invalidArgument(flag + ": given twice");
    if (i + 3 >= argc) return invalidArgument(flag + ": expected three values X Y Z (m, frame W)");
    for (int k = 0; k < 3; ++k) {
      auto v = parseFinite(flag + " " + "XYZ"[k], argv[i + 1 + k]);
      if (!v.ok()) return v.status();
      out.v[k] = *v;
    }
    out.given = true;
    i += 3;
  }
  return out;
}

}  // namespace poise::cli
