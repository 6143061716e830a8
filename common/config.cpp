#include "common/config.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <sstream>

namespace poise {
namespace {

Status parseDouble(const std::string& key, const std::string& v, double* out) {
  char* end = nullptr;
  errno = 0;
  const double d = std::strtod(v.c_str(), &end);
  if (v.empty() || *end != '\0' || errno == ERANGE || !std::isfinite(d))
    return invalidArgument(key + ": expected a finite number, got '" + v + "'");
  *out = d;
  return Status::Ok();
}

std::string fmt(double d) {
  std::ostringstream ss;
  ss.precision(17);
  ss << d;
  return ss.str();
}

void flatten(const YAML::Node& node, const std::string& prefix, std::vector<std::pair<std::string, YAML::Node>>* out) {
  for (const auto& kv : node) {
    const std::string key = prefix.empty() ? kv.first.Scalar() : prefix + "." + kv.first.Scalar();
    if (kv.second.IsMap())
      flatten(kv.second, key, out);
    else
      out->push_back({key, kv.second});
  }
}

}  // namespace

void ConfigBinder::bind(const std::string& key, double* f) {
  fields_[key] = {[key, f](const std::string& v) { return parseDouble(key, v, f); }, [f] { return fmt(*f); }};
}

void ConfigBinder::bind(const std::string& key, int* f) {
  fields_[key] = {[key, f](const std::string& v) {
                    char* end = nullptr;
                    errno = 0;
                    const long x = std::strtol(v.c_str(), &end, 10);
                    if (v.empty() || *end != '\0' || errno == ERANGE || x < INT32_MIN || x > INT32_MAX)
                      return invalidArgument(key + ": expected an integer, got '" + v + "'");
                    *f = static_cast<int>(x);
                    return Status::Ok();
                  },
                  [f] { return std::to_string(*f); }};
}

void ConfigBinder::bind(const std::string& key, uint64_t* f) {
  fields_[key] = {[key, f](const std::string& v) {
                    char* end = nullptr;
                    errno = 0;
                    const unsigned long long x = std::strtoull(v.c_str(), &end, 10);
                    if (v.empty() || v[0] == '-' || *end != '\0' || errno == ERANGE)
                      return invalidArgument(key + ": expected a non-negative integer, got '" + v + "'");
                    *f = x;
                    return Status::Ok();
                  },
                  [f] { return std::to_string(*f); }};
}

void ConfigBinder::bind(const std::string& key, int64_t* f) {
  fields_[key] = {[key, f](const std::string& v) {
                    char* end = nullptr;
                    errno = 0;
                    const long long x = std::strtoll(v.c_str(), &end, 10);
                    if (v.empty() || *end != '\0' || errno == ERANGE) return invalidArgument(key + ": expected an integer, got '" + v + "'");
                    *f = x;
                    return Status::Ok();
                  },
                  [f] { return std::to_string(*f); }};
}

void ConfigBinder::bind(const std::string& key, bool* f) {
  fields_[key] = {[key, f](const std::string& v) {
                    if (v == "true" || v == "1") *f = true;
                    else if (v == "false" || v == "0") *f = false;
                    else return invalidArgument(key + ": expected true or false, got '" + v + "'");
                    return Status::Ok();
                  },
                  [f] { return std::string(*f ? "true" : "false"); }};
}

void ConfigBinder::bind(const std::string& key, std::string* f) {
  fields_[key] = {[f](const std::string& v) {
                    *f = v;
                    return Status::Ok();
                  },
                  [f] { return *f; }};
}

Status ConfigBinder::set(const std::string& key, const std::string& value) {
  auto it = fields_.find(key);
  if (it == fields_.end()) return invalidArgument(key + ": unknown config key");
  return it->second.set(value);
}

Status ConfigBinder::setAssignment(const std::string& a) {
  const size_t eq = a.find('=');
  if (eq == std::string::npos || eq == 0) return invalidArgument("'" + a + "': expected key=value");
  return set(a.substr(0, eq), a.substr(eq + 1));
}

Status ConfigBinder::loadYamlFile(const std::string& path) { return loadYamlFile(path, {}); }

Status ConfigBinder::loadYamlFile(const std::string& path, const std::vector<std::string>& sections) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::BadFile&) {
    return notFound(path + ": cannot open file");
  } catch (const YAML::Exception& e) {
    return invalidArgument(path + ": YAML parse error at line " + std::to_string(e.mark.line + 1) + ": " + e.msg);
  }
  if (root.IsNull()) return Status::Ok();
  if (!root.IsMap()) return invalidArgument(path + ": expected a mapping at the top level");
  std::vector<std::pair<std::string, YAML::Node>> items;
  flatten(root, "", &items);
  for (const auto& [key, node] : items) {
    if (!sections.empty()) {
      const std::string section = key.substr(0, key.find('.'));
      if (std::find(sections.begin(), sections.end(), section) == sections.end() &&
          std::find(sections.begin(), sections.end(), key) == sections.end())
        continue;
    }
    if (!node.IsScalar()) return invalidArgument(path + ": " + key + ": expected a scalar value");
    POISE_RETURN_IF_ERROR(set(key, node.Scalar()).withContext(path));
  }
  return Status::Ok();
}

std::vector<std::string> ConfigBinder::keys() const {
  std::vector<std::string> k;
  for (const auto& kv : fields_) k.push_back(kv.first);
  return k;
}

std::string ConfigBinder::dump() const {
  std::string out;
  for (const auto& [k, f] : fields_) out += k + ": " + f.get() + "\n";
  return out;
}

}  // namespace poise
