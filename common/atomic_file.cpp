#include "common/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>

namespace poise {

uint64_t fnv1a64(const void* data, size_t size, uint64_t h) {
  const auto* p = static_cast<const unsigned char*>(data);
  for (size_t i = 0; i < size; ++i) {
    h ^= p[i];
    h *= 1099511628211ull;
  }
  return h;
}

Status writeFileAtomically(const std::string& path, const std::string& bytes) {
  const std::string tmp = path + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (fd < 0) return Status(StatusCode::kUnavailable, tmp + ": cannot create: " + std::strerror(errno));
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      const std::string err = std::strerror(errno);
      ::close(fd);
      ::unlink(tmp.c_str());
      return Status(StatusCode::kUnavailable, tmp + ": write failed: " + err);
    }
    done += static_cast<size_t>(n);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0) {
    ::unlink(tmp.c_str());
    return Status(StatusCode::kUnavailable, tmp + ": fsync/close failed");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    ::unlink(tmp.c_str());
    return Status(StatusCode::kUnavailable, path + ": rename failed: " + std::strerror(errno));
  }
  // The rename is durable only once the directory entry is on disk (best effort: some file
  // systems refuse fsync on directories, and the file itself is complete).
  const size_t slash = path.rfind('/');
  const std::string dir = slash == std::string::npos ? "." : (slash == 0 ? "/" : path.substr(0, slash));
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    (void)::fsync(dfd);
    ::close(dfd);
  }
  return Status::Ok();
}

Result<std::string> readWholeFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return notFound(path + ": cannot open file");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string sealWithChecksum(const std::string& payload, const char tag[8]) {
  const uint64_t sum = fnv1a64(payload.data(), payload.size());
  std::string out = payload;
  out.append(tag, 8);
  out.append(reinterpret_cast<const char*>(&sum), 8);
  return out;
}

Result<std::string> openSealed(const std::string& bytes, const char tag[8], const std::string& path) {
  if (bytes.size() < 16) return dataLoss(path + ": truncated (" + std::to_string(bytes.size()) + " bytes)");
  if (std::memcmp(bytes.data() + bytes.size() - 16, tag, 8) != 0)
    return dataLoss(path + ": not a '" + std::string(tag, 8) + "' file, or truncated");
  uint64_t sum;
  std::memcpy(&sum, bytes.data() + bytes.size() - 8, 8);
  const size_t n = bytes.size() - 16;
  if (fnv1a64(bytes.data(), n) != sum) return dataLoss(path + ": checksum mismatch (file corrupted)");
  return bytes.substr(0, n);
}

Status checkWritableFolder(const std::string& dir) {
  const std::string probe = dir + "/.poise-write-probe-" + std::to_string(::getpid());
  const Status st = writeFileAtomically(probe, "probe\n");
  ::unlink(probe.c_str());
  return st;
}

}  // namespace poise
