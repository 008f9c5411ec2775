// A thin RAII layer over SQLite: the one place that prepares statements, binds parameters and
// reads columns. Failures throw DatabaseError with SQLite's code and the statement.
#pragma once

#include "rules/error.hpp"

#include <cstdint>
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
    Statement(sqlite3* db, Sql sql);
    ~Statement();
    Statement(Statement&& o) noexcept
        : db_(o.db_)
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
    sqlite3_stmt* stmt_ = nullptr;
};

enum class OpenMode { read_only, read_write, create };

class Database {
public:
    Database(const std::string& path, OpenMode mode);
    ~Database();
    Database(const Database&) = delete;
    Database& operator=(const Database&) = delete;

    const std::string& path() const { return path_; }
    Statement prepare(Sql sql) { return Statement(db_, sql); }
    // The same statement, prepared once per database and reset: for statements run per row of
    // a bulk write, whose preparation would otherwise cost as much as the insert.
    Statement& cached(Sql sql);
    // Runs one or more statements without parameters (schema changes, pragmas).
    void exec(Sql sql);
    std::int64_t last_insert_id() const;
    bool read_only() const { return read_only_; }

private:
    std::string path_;
    sqlite3* db_ = nullptr;
    bool read_only_;
    std::unordered_map<const char*, Statement> cached_; // by the address of the constant text
};

// BEGIN IMMEDIATE on construction (so a second writer waits at the start, not mid-way),
// ROLLBACK on destruction unless committed.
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
