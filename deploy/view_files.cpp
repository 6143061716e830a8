#include "deploy/view_files.h"

#include <algorithm>
#include <filesystem>
#include <regex>

namespace poise::view {
namespace {

namespace fs = std::filesystem;

// True when `p` lies strictly below `root` (both canonical), compared segment by segment so that
// /a/bc is not taken as under /a/b.
bool isUnder(const fs::path& p, const fs::path& root) {
  auto [r, q] = std::mismatch(root.begin(), root.end(), p.begin(), p.end());
  return r == root.end() && q != p.end();
}

}  // namespace

Status checkRelativePath(const std::string& rel) {
  if (rel.empty()) return invalidArgument("mesh path: empty");
  if (rel.find('\0') != std::string::npos) return invalidArgument("mesh path: contains a NUL byte");
  if (rel.find('\\') != std::string::npos) return invalidArgument("mesh path: contains a backslash");
  if (rel.front() == '/') return invalidArgument("mesh path: '" + rel + "' is absolute; only files under the robot's folder are served");
  size_t start = 0;
  while (start <= rel.size()) {
    const size_t end = std::min(rel.find('/', start), rel.size());
    const std::string segment = rel.substr(start, end - start);
    if (segment.empty()) return invalidArgument("mesh path: '" + rel + "' has an empty segment ('//' or a trailing '/')");
    if (segment == "." || segment == "..") return invalidArgument("mesh path: '" + rel + "' has a '" + segment + "' segment");
    start = end + 1;
  }
  return Status();
}

MeshFiles::MeshFiles(const std::string& urdf_text, const std::string& urdf_dir) {
  std::error_code ec;
  const fs::path dir = urdf_dir.empty() ? fs::path(".") : fs::path(urdf_dir);
  const fs::path canonical = fs::canonical(dir, ec);
  root_ = ec ? fs::absolute(dir).lexically_normal().string() : canonical.string();
  const std::regex mesh_re(R"re(<mesh\s[^>]*filename\s*=\s*"([^"]+)")re");
  const std::string prefix = "package://";
  for (std::sregex_iterator it(urdf_text.begin(), urdf_text.end(), mesh_re), end; it != end; ++it) {
    const std::string name = (*it)[1];
    const std::string rel = name.rfind(prefix, 0) == 0 ? name.substr(prefix.size()) : name;
    if (std::find(named_.begin(), named_.end(), rel) == named_.end()) named_.push_back(rel);
  }
}

Result<std::string> MeshFiles::find(const std::string& rel) const {
  if (Status st = checkRelativePath(rel); !st.ok()) return st;
  if (std::find(named_.begin(), named_.end(), rel) == named_.end())
    return notFound("mesh " + rel + ": not a mesh file the robot's URDF names");
  const size_t slash = rel.find('/');
  std::vector<std::string> candidates;
  if (slash != std::string::npos) candidates.push_back(rel.substr(slash + 1));  // PKG/PATH -> PATH
  candidates.push_back(rel);
  const fs::path root(root_);
  for (const std::string& cand : candidates) {
    std::error_code ec;
    const fs::path file = fs::canonical(root / cand, ec);  // resolves every symlink on the way
    if (ec || !isUnder(file, root) || !fs::is_regular_file(file, ec)) continue;
    return file.string();
  }
  return notFound("mesh " + rel + ": no such file under " + root_ + " (a symlink out of that folder is not followed)");
}

nlohmann::json MeshFiles::listing() const {
  nlohmann::json out = nlohmann::json::object();
  for (const std::string& rel : named_) out["/robot/mesh/" + rel] = find(rel).ok();
  return out;
}

}  // namespace poise::view
