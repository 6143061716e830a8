// Files on disk: whole-file reads, atomic writes (write PATH.tmp, fsync, rename over PATH) and the
// FNV-1a 64-bit checksum used by every Poise file format. A crash mid-write leaves the previous
// file intact. Thread-safe (no shared state).
#pragma once

#include <cstdint>
#include <string>

#include "common/status.h"

namespace poise {

uint64_t fnv1a64(const void* data, size_t size, uint64_t seed = 14695981039346656037ull);
Status writeFileAtomically(const std::string& path, const std::string& bytes);
Result<std::string> readWholeFile(const std::string& path);
// Ok when a file can be written atomically in `dir` (a probe written and removed); else the
// write's error. A read-only or full folder then fails at start, in one line.
Status checkWritableFolder(const std::string& dir);

// A checksummed envelope: payload + 8-byte tag + FNV-1a of the payload. seal() appends, open()
// verifies and strips; errors name the path and say what is wrong.
std::string sealWithChecksum(const std::string& payload, const char tag[8]);
Result<std::string> openSealed(const std::string& bytes, const char tag[8], const std::string& path);

}  // namespace poise
