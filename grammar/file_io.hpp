// Writing files so that an interrupted run never leaves a truncated one, and so that no output
// path, however odd, replaces something it should not.
#pragma once

#include <functional>
#include <string>
#include <string_view>

namespace rapport::grammar {

// Writes `content` to the output `path`:
// - a regular file, or a new one, is written to a temporary file beside it, flushed to disk and
//   renamed over it, so a reader sees the old file or the new one, never a part; an existing
//   file keeps its mode and owner (a new one gets 0666 less the umask);
// - a symbolic link is followed and its target replaced, the link kept;
// - a FIFO, a character device (/dev/null) or the file standard output already writes to
//   (/dev/stdout, /proc/self/fd/1) is written directly, as it cannot be replaced; `-` is
//   standard output;
// - a folder, a dangling link, a block device or a socket is refused.
// Temporary files that a killed run left beside `path` are removed first. Throws IoError; on
// failure `path` is untouched and no temporary file remains.
void write_file_atomically(const std::string& path, std::string_view content);

// Makes sure `path` is a folder that can be written into, creating it and its parents if
// needed. Throws IoError naming the path: not a folder, a dangling link, cannot create.
void ensure_folder(const std::string& path);

// An exclusive flock on a folder's own descriptor, held while the object lives: writers of one
// folder (learn, compile) go one at a time, and no lock file is left behind (the lock goes with
// the process, even a killed one). When another process holds it, `on_wait` is called once and
// the lock is waited for, without a bound: the wait ends when that writer does. Throws IoError.
class FolderLock {
public:
    FolderLock(const std::string& folder, const std::function<void()>& on_wait);
    ~FolderLock();
    FolderLock(const FolderLock&) = delete;
    FolderLock& operator=(const FolderLock&) = delete;

    int fd() const { return fd_; }

private:
    int fd_ = -1;
};

// A short fingerprint of a file's content (FNV-1a, 64 bits, in hex): tells whether a file is
// the one a recorded state belongs to. Not for security.
std::string content_hash(std::string_view content);

} // namespace rapport::grammar
