#include "grammar/file_io.hpp"

#include "rules/error.hpp"

#include <cerrno>
#include <climits>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <dirent.h>
#include <fcntl.h>
#include <filesystem>
#include <random>
#include <string>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

namespace rapport::grammar {

namespace {

std::string directory_of(const std::string& path) {
    const auto slash = path.rfind('/');
    return slash == std::string::npos ? "." : slash == 0 ? "/" : path.substr(0, slash);
}

std::string name_of(const std::string& path) {
    const auto slash = path.rfind('/');
    return slash == std::string::npos ? path : path.substr(slash + 1);
}

[[noreturn]] void fail(const std::string& path, const char* what, int error) {
    throw IoError(path + ": " + what + ": " + std::strerror(error));
}

// Writes all of `content` to `fd`; 0, or the errno of the failure.
int write_all(int fd, std::string_view content) {
    const char* data = content.data();
    std::size_t left = content.size();
    while (left > 0) {
        const ssize_t n = ::write(fd, data, left);
        if (n < 0) {
            if (errno == EINTR) continue;
            return errno;
        }
        data += n;
        left -= static_cast<std::size_t>(n);
    }
    return 0;
}

// A temporary file is PATH.tmp.XXXXXX, locked (flock) by its writer from creation to rename, so
// that a later run can tell one a killed writer left behind from one being written.
constexpr std::string_view temp_infix = ".tmp.";
constexpr std::size_t temp_suffix_length = 6;

// Removes the temporary files of `target` whose writers are gone: unlocked, and older than a
// second (a writer locks its file right after creating it).
void remove_stale_temporaries(const std::string& target) {
    const std::string folder = directory_of(target);
    const std::string prefix = name_of(target) + std::string(temp_infix);
    DIR* dir = ::opendir(folder.c_str());
    if (!dir) return; // the write itself will say why the folder cannot be used
    const std::time_t now = std::time(nullptr);
    while (const dirent* entry = ::readdir(dir)) {
        const std::string_view name = entry->d_name;
        if (!name.starts_with(prefix) || name.size() != prefix.size() + temp_suffix_length)
            continue;
        const std::string path = folder + "/" + std::string(name);
        const int fd = ::open(path.c_str(), O_RDONLY | O_NOFOLLOW | O_CLOEXEC | O_NONBLOCK);
        if (fd < 0) continue;
        struct stat st {};
        if (::fstat(fd, &st) == 0 && S_ISREG(st.st_mode) && now - st.st_mtime >= 1 &&
            ::flock(fd, LOCK_EX | LOCK_NB) == 0)
            ::unlink(path.c_str());
        ::close(fd);
    }
    ::closedir(dir);
}

// Creates and locks a new temporary file beside `target` with the given mode (less the umask,
// as for any new file); its descriptor, with its name in `temp`.
int create_temporary(const std::string& target, mode_t mode, std::string& temp) {
    static constexpr char letters[] =
        "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789";
    thread_local std::mt19937_64 random{std::random_device{}() ^
                                        static_cast<std::uint64_t>(::getpid())};
    for (int attempt = 0; attempt < 100; ++attempt) {
        temp = target + std::string(temp_infix);
        for (std::size_t i = 0; i < temp_suffix_length; ++i)
            temp += letters[random() % (sizeof letters - 1)];
        const int fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, mode);
        if (fd >= 0) {
            ::flock(fd, LOCK_EX);
            return fd;
        }
        if (errno != EEXIST) return -1;
    }
    errno = EEXIST;
    return -1;
}

// Writes into an existing node that cannot be replaced (a FIFO, a character device).
void write_directly(const std::string& path, std::string_view content) {
    const int fd = ::open(path.c_str(), O_WRONLY | O_CLOEXEC | O_NOCTTY);
    if (fd < 0) fail(path, "cannot open for writing", errno);
    const int error = write_all(fd, content);
    if (::close(fd) != 0 && error == 0 && errno != EINTR) fail(path, "cannot write", errno);
    if (error != 0) fail(path, "cannot write", error);
}

void write_standard_output(const std::string& path, std::string_view content) {
    std::fflush(stdout);
    if (const int error = write_all(STDOUT_FILENO, content)) fail(path, "cannot write", error);
}

bool is_standard_output(const struct stat& st) {
    struct stat out {};
    return ::fstat(STDOUT_FILENO, &out) == 0 && out.st_dev == st.st_dev && out.st_ino == st.st_ino;
}

// Replaces the regular file (or creates the file) `target` through a temporary file and a
// rename; `existing` is the file's status when it exists.
void replace_file(const std::string& path, const std::string& target, std::string_view content,
                  const struct stat* existing) {
    remove_stale_temporaries(target);
    std::string temp;
    const int fd = create_temporary(target, existing ? existing->st_mode & 07777 : 0666, temp);
    if (fd < 0) fail(path, "cannot create a temporary file beside it", errno);
    auto abandon = [&](const char* what, int error) {
        ::close(fd);
        ::unlink(temp.c_str());
        fail(path, what, error);
    };
    if (existing) {
        // The new file is the old one's successor: same owner (where we may give it) and mode.
        // The mode is set again after the owner, since chown clears set-id bits.
        if (::fchown(fd, existing->st_uid, existing->st_gid) != 0)
            (void)::fchown(fd, static_cast<uid_t>(-1), existing->st_gid);
        ::fchmod(fd, existing->st_mode & 07777);
    }
    if (const int error = write_all(fd, content)) abandon("cannot write", error);
    if (::fsync(fd) != 0) abandon("cannot flush to disk", errno);
    // Closing releases the lock; the file is complete, and renamed at once.
    if (::close(fd) != 0) {
        const int error = errno;
        ::unlink(temp.c_str());
        fail(path, "cannot close", error);
    }
    if (::rename(temp.c_str(), target.c_str()) != 0) {
        const int error = errno;
        ::unlink(temp.c_str());
        fail(path, "cannot replace", error);
    }
    // Make the rename itself durable.
    const int dir = ::open(directory_of(target).c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (dir >= 0) {
        ::fsync(dir);
        ::close(dir);
    }
}

// Where a dangling link points, for the message.
std::string link_target(const std::string& path) {
    std::error_code error;
    const auto target = std::filesystem::read_symlink(path, error);
    return error ? std::string("a missing file") : target.string();
}

} // namespace

void write_file_atomically(const std::string& path, std::string_view content) {
    if (path == "-") return write_standard_output("standard output", content);
    if (path.empty()) throw IoError("an output file name is empty");
    struct stat st {};
    if (::stat(path.c_str(), &st) != 0) {
        const int error = errno;
        if (error != ENOENT) fail(path, "cannot write there", error);
        struct stat link {};
        if (::lstat(path.c_str(), &link) == 0 && S_ISLNK(link.st_mode))
            throw IoError(path + ": a link to " + link_target(path) +
                          ", which does not exist; give the file itself");
        return replace_file(path, path, content, nullptr);
    }
    if (is_standard_output(st)) return write_standard_output(path, content);
    if (S_ISFIFO(st.st_mode) || S_ISCHR(st.st_mode)) return write_directly(path, content);
    if (S_ISDIR(st.st_mode)) throw IoError(path + ": is a folder; give a file name");
    if (!S_ISREG(st.st_mode))
        throw IoError(path + ": not a regular file (a block device or a socket); give a file name");
    // A link is followed, so that the file it names is replaced and the link kept.
    char resolved[PATH_MAX];
    if (!::realpath(path.c_str(), resolved)) fail(path, "cannot resolve", errno);
    replace_file(path, resolved, content, &st);
}

void ensure_folder(const std::string& path) {
    if (path.empty()) throw IoError("an output folder name is empty");
    struct stat st {};
    if (::stat(path.c_str(), &st) == 0) {
        if (!S_ISDIR(st.st_mode))
            throw IoError(path + ": not a folder; give a folder to write into");
        return;
    }
    if (errno != ENOENT) fail(path, "cannot use as a folder", errno);
    struct stat link {};
    if (::lstat(path.c_str(), &link) == 0 && S_ISLNK(link.st_mode))
        throw IoError(path + ": a link to " + link_target(path) +
                      ", which does not exist; give an existing folder or a new name");
    std::error_code error;
    std::filesystem::create_directories(path, error);
    if (error) throw IoError(path + ": cannot create the folder: " + error.message());
}

std::string content_hash(std::string_view content) {
    std::uint64_t h = 14695981039346656037ULL;
    for (const unsigned char c : content) {
        h ^= c;
        h *= 1099511628211ULL;
    }
    char hex[17];
    std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(h));
    return hex;
}

FolderLock::FolderLock(const std::string& folder, const std::function<void()>& on_wait) {
    fd_ = ::open(folder.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (fd_ < 0) throw IoError(folder + ": cannot open folder: " + std::strerror(errno));
    if (::flock(fd_, LOCK_EX | LOCK_NB) == 0) return;
    if (errno == EWOULDBLOCK) {
        if (on_wait) on_wait();
        int rc;
        while ((rc = ::flock(fd_, LOCK_EX)) != 0 && errno == EINTR) {}
        if (rc == 0) return;
    }
    const int error = errno;
    ::close(fd_);
    throw IoError(folder + ": cannot lock the folder: " + std::strerror(error));
}

FolderLock::~FolderLock() {
    ::close(fd_);
}

} // namespace rapport::grammar
