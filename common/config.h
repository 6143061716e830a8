// ConfigBinder: binds dotted names to the fields of plain config structs, so one struct loads from
// a YAML section and takes command-line overrides (`--set env.action_bound=0.03`) the same way.
//
// Contract: the binder holds pointers into structs the caller owns and must outlive it. Unknown
// keys and unparsable values are errors that name the key; nothing is half-applied silently (a
// failed set leaves that field unchanged). Not thread-safe; used during start-up only.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "common/status.h"

namespace poise {

class ConfigBinder {
 public:
  void bind(const std::string& key, double* field);
  void bind(const std::string& key, int* field);
  void bind(const std::string& key, uint64_t* field);
  void bind(const std::string& key, int64_t* field);
  void bind(const std::string& key, bool* field);
  void bind(const std::string& key, std::string* field);

  // Sets one field from its text form.
  Status set(const std::string& key, const std::string& value);
  // Applies "key=value".
  Status setAssignment(const std::string& assignment);
  // Applies every scalar under the YAML file's top-level mapping (nested maps become dotted keys).
  Status loadYamlFile(const std::string& path);
  // The same, applying only keys under the given sections ("env", "replay", ...) or equal to a
  // listed dotted key ("learner.batch_size"): every process reads the one preset file and takes
  // what it uses; other keys are skipped, keys of a listed section must still be bound.
  Status loadYamlFile(const std::string& path, const std::vector<std::string>& sections);
  std::vector<std::string> keys() const;
  // "key: value" lines of the current values, sorted; for logs and run folders.
  std::string dump() const;

 private:
  struct Field {
    std::function<Status(const std::string&)> set;
    std::function<std::string()> get;
  };
  std::map<std::string, Field> fields_;
};

}  // namespace poise
