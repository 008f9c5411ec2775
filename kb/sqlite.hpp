// A thin RAII layer over SQLite: the one place that prepares statements, binds parameters and
// reads columns. Failures throw DatabaseError with SQLite's code and a message that names the
// file and says what to do (the statement only with RAPPORT_DEBUG set).
#pragma once

#include "rules/error.hpp"

#include <chrono>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>

struct sqlite3;
struct sqlite3_stmt;

namespace rapport::kb {

class DatabaseError : public IoError {
public:
    DatabaseError(int code, const std::string& message)
        : IoError(message)
        , code_(code) {}
    int code() const { return code_; }

private:
    int code_;
};

// SQL text that is a constant of the program: it can only be made from a string literal (or
// another constant expression), so no SQL is ever built from data; values go in as bound
// parameters.
class Sql {
public:
    consteval Sql(const char* text)
        : text_(text) {}
    std::string_view text() const { return text_; }
    const char* data() const { return text_; }

private:
    const char* text_;
};

class Statement {
public:
    // `path` names the knowledge base in messages; it must outlive the statement.
    Statement(sqlite3* db, const std::string& path, Sql sql);
    ~Statement();
    Statement(Statement&& o) noexcept
        : db_(o.db_)
        , path_(o.path_)
        , stmt_(o.stmt_) {
        o.stmt_ = nullptr;
    }
    Statement(const Statement&) = delete;
    Statement& operator=(const Statement&) = delete;
    Statement& operator=(Statement&&) = delete;

    // Parameters are 1-based, as in SQLite.
    Statement& bind(int index, std::int64_t value);
    Statement& bind(int index, double value);
    Statement& bind(int index, std::string_view value);
    Statement& bind(int index, std::nullopt_t);
    Statement& bind(int index, const std::optional<std::string>& value);
    Statement& bind(int index, const std::optional<double>& value);
    Statement& bind(int index, const std::optional<std::int64_t>& value);
    Statement& bind(int index, const char* value) { return bind(index, std::string_view(value)); }
    Statement& bind(int index, const std::string& value) {
        return bind(index, std::string_view(value));
    }
    Statement& bind(int index, int value) { return bind(index, static_cast<std::int64_t>(value)); }

    // Binds all arguments in order, from parameter 1.
    template <typename... Args>
    Statement& bind_all(const Args&... args) {
        int i = 0;
        (bind(++i, args), ...);
        return *this;
    }

    // Steps once: true when a row is available.
    bool step();
    // Runs a statement that returns no rows (or ignores them), then resets it for reuse.
    void run();
    void reset();

    std::int64_t integer(int column) const;
    double real(int column) const;
    std::string text(int column) const;
    bool is_null(int column) const;

private:
    [[noreturn]] void fail(int code) const;
    sqlite3* db_;
    const std::string* path_;
    sqlite3_stmt* stmt_ = nullptr;
};

// read_only: an existing file, never written; read_write: an existing file; create: made if
// missing; memory: a private database that lives as long as the object (tests; path ":memory:").
enum class OpenMode { read_only, read_write, create, memory };

// Told once per database when a write has waited a second for another writer, with how long
// it waits in all (the busy timeout) before failing.
using WaitNotice = std::function<void(const std::string& path, int timeout_ms)>;

// How long a writer waits for another one: 5 s, or RAPPORT_BUSY_TIMEOUT_MS.
int busy_timeout_ms();

class Database {
public:
    // Refuses, before SQLite sees them, names that are no file (empty, ":memory:" unless the
    // mode is memory, URIs such as "file:x?mode=memory") and paths that are not a regular file
    // (a folder, a dangling symbolic link, a device or pipe) or whose folder is missing, so
    // that a mistake creates nothing.
    Database(const std::string& path, OpenMode mode, WaitNotice on_wait = {});
    ~Database();
    Database(const Database&) = delete;
    Database& operator=(const Database&) = delete;

    const std::string& path() const { return path_; }
    Statement prepare(Sql sql) { return Statement(db_, path_, sql); }
    // The same statement, prepared once per database and reset: for statements run per row of
    // a bulk write, whose preparation would otherwise cost as much as the insert.
    Statement& cached(Sql sql);
    // Runs one or more statements without parameters (schema changes, pragmas).
    void exec(Sql sql);
    std::int64_t last_insert_id() const;
    bool read_only() const { return read_only_; }

private:
    static int on_busy(void* self, int count);
    std::string path_;
    sqlite3* db_ = nullptr;
    bool read_only_;
    std::unordered_map<const char*, Statement> cached_; // by the address of the constant text
    WaitNotice on_wait_;
    bool told_waiting_ = false;
    std::chrono::steady_clock::time_point busy_since_;
};

// BEGIN IMMEDIATE on construction (so a second writer waits at the start, not mid-way),
// ROLLBACK on destruction unless committed. The three statements are prepared once per
// database (Database::cached): a service commits one small transaction per obsel.
class Transaction {
public:
    explicit Transaction(Database& db);
    ~Transaction();
    Transaction(const Transaction&) = delete;
    Transaction& operator=(const Transaction&) = delete;
    void commit();

private:
    Database& db_;
    bool done_ = false;
};

} // namespace rapport::kb
