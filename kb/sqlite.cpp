#include "kb/sqlite.hpp"

#include <sqlite3.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <sys/stat.h>
#include <thread>
#include <unistd.h>

namespace rapport::kb {

int busy_timeout_ms() {
    if (const char* env = std::getenv("RAPPORT_BUSY_TIMEOUT_MS")) {
        char* end = nullptr;
        const long ms = std::strtol(env, &end, 10);
        if (end != env && *end == '\0' && ms >= 0 && ms <= 3'600'000) return static_cast<int>(ms);
    }
    return 5000;
}

namespace {

std::string seconds(int ms) {
    char text[32];
    std::snprintf(text, sizeof text, "%g s", ms / 1000.0);
    return text;
}

constexpr const char* not_saved = ": the change being written was not saved; ";

// What went wrong with the knowledge base at `path`, in the user's words and with what to do.
// The statement is of no use to a user: it is added only with RAPPORT_DEBUG set (bug reports).
std::string describe(sqlite3* db, int code, const std::string& path, std::string_view sql = {}) {
    // The errno of the failed system call, where SQLite's code is too coarse (an I/O error
    // can be a full disk, a file-size limit or a read-only disk).
    const int system_errno = db ? sqlite3_system_errno(db) : 0;
    const std::string sqlite_says = db ? sqlite3_errmsg(db) : sqlite3_errstr(code);
    std::string what;
    const int primary = code & 0xFF;
    if (primary == SQLITE_FULL || (primary == SQLITE_IOERR && system_errno == ENOSPC)) {
        what = std::string("disk full") + not_saved + "free space and run the command again";
    } else if (primary == SQLITE_IOERR && system_errno == EFBIG) {
        what = std::string("file-size limit reached (ulimit -f)") + not_saved +
               "raise the limit or free space and run the command again";
    } else if (primary == SQLITE_READONLY || (primary == SQLITE_IOERR && system_errno == EROFS)) {
        what = "read-only: the knowledge base cannot be written (the file, its folder or its disk "
               "is read-only); commands that only read it still work";
    } else if (primary == SQLITE_IOERR) {
        what = "input/output error (" +
               std::string(system_errno ? std::strerror(system_errno) : sqlite_says) + ")" +
               not_saved + "check the disk and run the command again";
    } else if (primary == SQLITE_BUSY || primary == SQLITE_LOCKED) {
        what = "the knowledge base is locked by another writer (waited " +
               seconds(busy_timeout_ms()) + "); try again when it finishes";
    } else if (primary == SQLITE_CANTOPEN) {
        what = "cannot open the knowledge base" +
               (system_errno ? ": " + std::string(std::strerror(system_errno)) : std::string());
    } else if (primary == SQLITE_NOTADB) {
        what = "not a Rapport knowledge base, or damaged (it is not an SQLite database)";
    } else if (primary == SQLITE_CORRUPT) {
        what = "the knowledge base is damaged (" + sqlite_says + "); restore it from a backup";
    } else {
        what = sqlite_says;
    }
    std::string message = path + ": " + what;
    if (!sql.empty() && std::getenv("RAPPORT_DEBUG"))
        message += " [in: " + std::string(sql.substr(0, 200)) + "]";
    return message;
}

std::string folder_of(const std::string& path) {
    const auto slash = path.rfind('/');
    return slash == std::string::npos ? "." : slash == 0 ? "/" : path.substr(0, slash);
}

std::string uri_escape(const std::string& path) {
    std::string out;
    for (const char c : path) {
        if (c == '%' || c == '?' || c == '#') {
            char hex[4];
            std::snprintf(hex, sizeof hex, "%%%02X", static_cast<unsigned char>(c));
            out += hex;
        } else {
            out += c;
        }
    }
    return out;
}

[[noreturn]] void refuse(const std::string& message) {
    throw DatabaseError(SQLITE_CANTOPEN, message);
}

// Names SQLite reads as something other than a file, and paths that are not a regular file or
// whose folder is missing: refused before SQLite sees them, so that a mistake creates nothing
// (SQLite would create the target of a dangling link, or a database that vanishes at exit).
void check_path(const std::string& path, OpenMode mode) {
    if (path.empty()) refuse("the knowledge base path is empty; give a file name");
    if (path == ":memory:")
        refuse("':memory:' is not a knowledge base file (a database in memory would keep "
               "nothing); give a file name");
    if (path.starts_with("file:"))
        refuse("'" + path + "': a URI is not a knowledge base path; give a file name (./" + path +
               " for a file named so)");
    struct stat st {};
    if (::lstat(path.c_str(), &st) == 0) {
        if (S_ISLNK(st.st_mode) && ::stat(path.c_str(), &st) != 0) {
            std::string target(4096, '\0');
            const ssize_t n = ::readlink(path.c_str(), target.data(), target.size());
            target.resize(n > 0 ? static_cast<std::size_t>(n) : 0);
            refuse(path + ": a symbolic link to '" + target +
                   "', which does not exist; remove the link or make it point at a knowledge base");
        }
        if (S_ISDIR(st.st_mode))
            refuse(path + ": is a folder, not a knowledge base file; give a file name");
        if (!S_ISREG(st.st_mode))
            refuse(path +
                   ": is not a regular file (a device, pipe or socket), not a knowledge base");
        return;
    }
    const int error = errno;
    if (error != ENOENT && error != ENOTDIR)
        refuse(path + ": cannot open the knowledge base: " + std::strerror(error));
    const std::string folder = folder_of(path);
    struct stat folder_stat {};
    const bool folder_exists = ::stat(folder.c_str(), &folder_stat) == 0;
    if (mode != OpenMode::create) {
        if (folder_exists && !S_ISDIR(folder_stat.st_mode))
            refuse(path + ": '" + folder + "' is not a folder");
        refuse(path + ": no knowledge base there (rapport ingest creates one)");
    }
    if (!folder_exists) refuse(path + ": folder '" + folder + "' does not exist");
    if (!S_ISDIR(folder_stat.st_mode)) refuse(path + ": '" + folder + "' is not a folder");
}

} // namespace

Statement::Statement(sqlite3* db, const std::string& path, Sql text)
    : db_(db)
    , path_(&path) {
    const std::string_view sql = text.text();
    const int rc =
        sqlite3_prepare_v2(db, sql.data(), static_cast<int>(sql.size()), &stmt_, nullptr);
    if (rc != SQLITE_OK) throw DatabaseError(rc, describe(db, rc, path, sql));
}

Statement::~Statement() {
    sqlite3_finalize(stmt_);
}

void Statement::fail(int code) const {
    const char* sql = sqlite3_sql(stmt_);
    throw DatabaseError(code, describe(db_, code, *path_, sql ? sql : ""));
}

Statement& Statement::bind(int index, std::int64_t value) {
    if (const int rc = sqlite3_bind_int64(stmt_, index, value); rc != SQLITE_OK) fail(rc);
    return *this;
}
Statement& Statement::bind(int index, double value) {
    if (const int rc = sqlite3_bind_double(stmt_, index, value); rc != SQLITE_OK) fail(rc);
    return *this;
}
Statement& Statement::bind(int index, std::string_view value) {
    if (const int rc = sqlite3_bind_text64(stmt_, index, value.data(), value.size(),
                                           SQLITE_TRANSIENT, SQLITE_UTF8);
        rc != SQLITE_OK)
        fail(rc);
    return *this;
}
Statement& Statement::bind(int index, std::nullopt_t) {
    if (const int rc = sqlite3_bind_null(stmt_, index); rc != SQLITE_OK) fail(rc);
    return *this;
}
Statement& Statement::bind(int index, const std::optional<std::string>& value) {
    return value ? bind(index, std::string_view(*value)) : bind(index, std::nullopt);
}

Statement& Statement::bind(int index, const std::optional<double>& value) {
    return value ? bind(index, *value) : bind(index, std::nullopt);
}
Statement& Statement::bind(int index, const std::optional<std::int64_t>& value) {
    return value ? bind(index, *value) : bind(index, std::nullopt);
}

bool Statement::step() {
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    sqlite3_reset(stmt_);
    fail(rc);
}

void Statement::run() {
    while (step()) {}
    reset();
}

void Statement::reset() {
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
}

std::int64_t Statement::integer(int column) const {
    return sqlite3_column_int64(stmt_, column);
}
double Statement::real(int column) const {
    return sqlite3_column_double(stmt_, column);
}
bool Statement::is_null(int column) const {
    return sqlite3_column_type(stmt_, column) == SQLITE_NULL;
}
std::string Statement::text(int column) const {
    const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(stmt_, column));
    return p ? std::string(p, static_cast<std::size_t>(sqlite3_column_bytes(stmt_, column)))
             : std::string();
}

Database::Database(const std::string& path, OpenMode mode, WaitNotice on_wait)
    : path_(path)
    , read_only_(mode == OpenMode::read_only)
    , on_wait_(std::move(on_wait)) {
    const bool in_memory = mode == OpenMode::memory;
    if (!in_memory) check_path(path, mode);
    int flags = mode == OpenMode::read_only    ? SQLITE_OPEN_READONLY
                : mode == OpenMode::read_write ? SQLITE_OPEN_READWRITE
                                               : SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE;
    const std::string folder = folder_of(path);
    const bool writable_folder = in_memory || ::access(folder.c_str(), W_OK) == 0;
    // Never SQLITE_OPEN_URI for a name the user gave: check_path refused "file:" names.
    std::string name = in_memory ? ":memory:" : path;
    if (mode == OpenMode::read_only && !writable_folder) {
        // On read-only media SQLite cannot make the WAL index beside the file; nobody can
        // write it there either, so reading it as immutable is safe.
        name = "file:" + uri_escape(path) + "?immutable=1";
        flags |= SQLITE_OPEN_URI;
    }
    const std::string read_only_folder =
        path + ": read-only: the folder '" + folder +
        "' cannot be written; copy the knowledge base to a writable folder (commands that only "
        "read it work here)";
    const int rc = sqlite3_open_v2(name.c_str(), &db_, flags | SQLITE_OPEN_NOMUTEX, nullptr);
    if (rc != SQLITE_OK) {
        const std::string message = !writable_folder && mode != OpenMode::read_only
                                        ? read_only_folder
                                        : describe(db_, rc, path);
        sqlite3_close(db_);
        db_ = nullptr;
        throw DatabaseError(rc, message);
    }
    if (!read_only_ && sqlite3_db_readonly(db_, "main") == 1) {
        // SQLite opens a file it may not write read-only, silently; say so now, not at the
        // first write.
        const std::string message =
            !writable_folder ? read_only_folder : describe(nullptr, SQLITE_READONLY, path);
        sqlite3_close(db_);
        db_ = nullptr;
        throw DatabaseError(SQLITE_READONLY, message);
    }
    sqlite3_extended_result_codes(db_, 1);
    sqlite3_busy_handler(db_, &Database::on_busy, this);
    try {
        exec("PRAGMA foreign_keys = ON");
        if (!read_only_ && !in_memory) {
            // Turning a new file to WAL takes the write lock while holding a read lock, for
            // which SQLite does not wait (two such waits could deadlock): a second process
            // creating the same file at the same moment gets SQLITE_BUSY at once. Retry it.
            const auto deadline =
                std::chrono::steady_clock::now() + std::chrono::milliseconds(busy_timeout_ms());
            for (;;) {
                try {
                    exec("PRAGMA journal_mode = WAL");
                    break;
                } catch (const DatabaseError& e) {
                    if ((e.code() & 0xFF) != SQLITE_BUSY ||
                        std::chrono::steady_clock::now() >= deadline)
                        throw;
                    std::this_thread::sleep_for(std::chrono::milliseconds(2));
                }
            }
            exec("PRAGMA synchronous = FULL");
        }
        // Touch the file so that "not a database" shows at open, not at the first query.
        prepare("SELECT count(*) FROM sqlite_master").run();
    } catch (const DatabaseError& e) {
        const std::string message =
            !writable_folder && mode != OpenMode::read_only ? read_only_folder : e.what();
        sqlite3_close(db_);
        db_ = nullptr;
        throw DatabaseError(e.code(), message);
    }
}

// SQLite's busy timeout, and a word to the user once a wait passes a second.
int Database::on_busy(void* self, int count) {
    auto& db = *static_cast<Database*>(self);
    const auto now = std::chrono::steady_clock::now();
    if (count == 0) db.busy_since_ = now;
    const auto waited = now - db.busy_since_;
    const int timeout = busy_timeout_ms();
    if (waited >= std::chrono::milliseconds(timeout)) return 0; // SQLITE_BUSY
    if (waited >= std::chrono::seconds(1) && !db.told_waiting_) {
        db.told_waiting_ = true;
        if (db.on_wait_) db.on_wait_(db.path_, timeout);
    }
    // Short sleeps first, as SQLite's own handler: most waits are for a short transaction.
    std::this_thread::sleep_for(std::chrono::milliseconds(count < 10 ? 1 + count : 20));
    return 1;
}

Database::~Database() {
    cached_.clear(); // statements are finalised before their database is closed
    sqlite3_close(db_);
}

Statement& Database::cached(Sql sql) {
    auto it = cached_.find(sql.data());
    if (it == cached_.end()) it = cached_.emplace(sql.data(), Statement(db_, path_, sql)).first;
    it->second.reset();
    return it->second;
}

void Database::exec(Sql text) {
    const std::string_view sql = text.text();
    char* error = nullptr;
    const int rc = sqlite3_exec(db_, std::string(sql).c_str(), nullptr, nullptr, &error);
    sqlite3_free(error); // sqlite3_errmsg() below says the same
    if (rc != SQLITE_OK) throw DatabaseError(rc, describe(db_, rc, path_, sql));
}

std::int64_t Database::last_insert_id() const {
    return sqlite3_last_insert_rowid(db_);
}

Transaction::Transaction(Database& db)
    : db_(db) {
    db_.cached("BEGIN IMMEDIATE").run();
}

Transaction::~Transaction() {
    if (!done_) {
        try {
            db_.cached("ROLLBACK").run();
        } catch (...) {
            // Nothing to do: SQLite rolls back an unfinished transaction when the file closes.
        }
    }
}

void Transaction::commit() {
    db_.cached("COMMIT").run();
    done_ = true;
}

} // namespace rapport::kb
