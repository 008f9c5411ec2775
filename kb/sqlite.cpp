#include "kb/sqlite.hpp"

#include <sqlite3.h>

#include <cstdio>
#include <cstdlib>
#include <unistd.h>

namespace rapport::kb {

namespace {

std::string describe(sqlite3* db, int code) {
    std::string message = db ? sqlite3_errmsg(db) : sqlite3_errstr(code);
    switch (code & 0xFF) {
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
        message += " (another process holds the knowledge base; try again later)";
        break;
    case SQLITE_READONLY:
        message += " (the knowledge base or its folder is read-only)";
        break;
    case SQLITE_FULL:
        message += " (the disk is full)";
        break;
    case SQLITE_IOERR:
        message += " (the disk may be full, or a file-size limit reached)";
        break;

    case SQLITE_NOTADB:
    case SQLITE_CORRUPT:
        message += " (not a Rapport knowledge base, or damaged)";
        break;
    default:
        break;
    }
    return message;
}

// How long a writer waits for another one; RAPPORT_BUSY_TIMEOUT_MS overrides it (tests).
int busy_timeout_ms() {
    if (const char* env = std::getenv("RAPPORT_BUSY_TIMEOUT_MS")) return std::atoi(env);
    return 5000;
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

} // namespace

Statement::Statement(sqlite3* db, Sql text)
    : db_(db) {
    const std::string_view sql = text.text();
    const int rc =
        sqlite3_prepare_v2(db, sql.data(), static_cast<int>(sql.size()), &stmt_, nullptr);
    if (rc != SQLITE_OK)
        throw DatabaseError(rc, describe(db, rc) + " in: " + std::string(sql.substr(0, 120)));
}

Statement::~Statement() {
    sqlite3_finalize(stmt_);
}

void Statement::fail(int code) const {
    const char* sql = sqlite3_sql(stmt_);
    throw DatabaseError(code,
                        describe(db_, code) + " in: " + std::string(sql ? sql : "").substr(0, 120));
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

Database::Database(const std::string& path, OpenMode mode)
    : path_(path)
    , read_only_(mode == OpenMode::read_only) {
    const bool in_memory = path == ":memory:";
    if (mode != OpenMode::create && !in_memory && ::access(path.c_str(), F_OK) != 0)
        throw DatabaseError(SQLITE_CANTOPEN, path + ": no knowledge base there");
    if (mode == OpenMode::create && !in_memory && ::access(folder_of(path).c_str(), F_OK) != 0)
        throw DatabaseError(SQLITE_CANTOPEN,
                            path + ": folder '" + folder_of(path) + "' does not exist");
    int flags = mode == OpenMode::read_only    ? SQLITE_OPEN_READONLY
                : mode == OpenMode::read_write ? SQLITE_OPEN_READWRITE
                                               : SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE;
    const std::string folder = folder_of(path);
    const bool writable_folder = in_memory || ::access(folder.c_str(), W_OK) == 0;
    std::string name = path;
    if (mode == OpenMode::read_only && !writable_folder) {
        // On read-only media SQLite cannot make the WAL index beside the file; nobody can
        // write it there either, so reading it as immutable is safe.
        name = "file:" + uri_escape(path) + "?immutable=1";
        flags |= SQLITE_OPEN_URI;
    }
    const int rc = sqlite3_open_v2(name.c_str(), &db_, flags | SQLITE_OPEN_NOMUTEX, nullptr);
    if (rc != SQLITE_OK) {
        std::string message = describe(db_, rc);
        if (!writable_folder && mode != OpenMode::read_only)
            message = "cannot write here: the folder '" + folder + "' is read-only";
        sqlite3_close(db_);
        db_ = nullptr;
        throw DatabaseError(rc, path + ": " + message);
    }
    sqlite3_extended_result_codes(db_, 1);
    sqlite3_busy_timeout(db_, busy_timeout_ms());
    try {
        exec("PRAGMA foreign_keys = ON");
        if (!read_only_) {
            exec("PRAGMA journal_mode = WAL");
            exec("PRAGMA synchronous = FULL");
        }
        // Touch the file so that "not a database" shows at open, not at the first query.
        prepare("SELECT count(*) FROM sqlite_master").run();
    } catch (const DatabaseError& e) {
        const std::string message =
            !writable_folder && mode != OpenMode::read_only
                ? "cannot write here: the folder '" + folder + "' is read-only"
                : describe(db_, e.code());

        sqlite3_close(db_);
        db_ = nullptr;
        throw DatabaseError(e.code(), path + ": " + message);
    }
}

Database::~Database() {
    cached_.clear(); // statements are finalised before their database is closed
    sqlite3_close(db_);
}

Statement& Database::cached(Sql sql) {
    auto it = cached_.find(sql.data());
    if (it == cached_.end()) it = cached_.emplace(sql.data(), Statement(db_, sql)).first;
    it->second.reset();
    return it->second;
}

void Database::exec(Sql text) {
    const std::string_view sql = text.text();
    char* error = nullptr;
    const int rc = sqlite3_exec(db_, std::string(sql).c_str(), nullptr, nullptr, &error);
    sqlite3_free(error); // sqlite3_errmsg() below says the same
    if (rc != SQLITE_OK)
        throw DatabaseError(rc, describe(db_, rc) + " in: " + std::string(sql.substr(0, 120)));
}

std::int64_t Database::last_insert_id() const {
    return sqlite3_last_insert_rowid(db_);
}

Transaction::Transaction(Database& db)
    : db_(db) {
    db_.exec("BEGIN IMMEDIATE");
}

Transaction::~Transaction() {
    if (!done_) {
        try {
            db_.exec("ROLLBACK");
        } catch (...) {
            // Nothing to do: SQLite rolls back an unfinished transaction when the file closes.
        }
    }
}

void Transaction::commit() {
    db_.exec("COMMIT");
    done_ = true;
}

} // namespace rapport::kb
