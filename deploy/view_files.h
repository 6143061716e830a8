// MeshFiles: which files `poise view` serves under /robot/mesh/ (deploy/view_server.h), and only
// those. The page asks for a URDF mesh package://PKG/PATH (or a relative filename PATH) as
// /robot/mesh/PKG/PATH; the file is PATH, else PKG/PATH, under the URDF's folder.
//
// Contract:
// - Built once from the URDF text and its folder. The folder, canonical (symlinks resolved), is
//   the one root files are served from; only the mesh paths the URDF names are ever looked up.
// - find(rel) takes the path as asked, after URL decoding (%2f is a '/' by then). It must be
//   relative, with no empty, "." or ".." segment, no NUL and no backslash: else invalidArgument
//   naming the rule (HTTP 400). Then, at every call (files may change while the view runs), the
//   candidate's canonical path must be a regular file under the root: else notFound (HTTP 404).
//   A symlink is followed only where it stays under the root.
// - listing(): every mesh path the URDF names, as the page asks for it ("/robot/mesh/" + rel),
//   and whether find() serves it now.
// - Immutable after construction; thread-safe.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/status.h"

namespace poise::view {

class MeshFiles {
 public:
  MeshFiles(const std::string& urdf_text, const std::string& urdf_dir);

  // The file to send for /robot/mesh/<rel>: its canonical path under root().
  Result<std::string> find(const std::string& rel) const;
  nlohmann::json listing() const;
  const std::string& root() const { return root_; }

 private:
  std::string root_;                // the URDF's folder, canonical
  std::vector<std::string> named_;  // the mesh paths the URDF names (package:// removed)
};

// The rules on a requested path's spelling (relative, no empty / "." / ".." segment, no NUL or
// backslash); invalidArgument naming the rule broken.
Status checkRelativePath(const std::string& rel);

}  // namespace poise::view
