// No SQL is built from strings at run time: kb::Sql can only be made from constants (its
// constructor is consteval), and this test scans the sources for anything that goes around it.
#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <regex>
#include <string>
#include <vector>

namespace fs = std::filesystem;

namespace {

// The lines of a source text that build or run SQL outside kb::Sql.
std::vector<std::string> sql_built_at_run_time(const std::string& text, bool is_sqlite_wrapper) {
    static const std::regex raw_api(R"(\bsqlite3_(prepare\w*|exec)\s*\()");
    static const std::regex keyword_literal_joined(
        R"rx("[^"\n]*\b(SELECT|INSERT|UPDATE|DELETE|CREATE|ALTER|DROP|PRAGMA|WHERE|VALUES)\b[^"\n]*"\s*\)?\s*\+|\+\s*"[^"\n]*\b(SELECT|INSERT|UPDATE|DELETE|WHERE|VALUES|FROM|SET)\b)rx");
    static const std::regex formatted(
        R"rx((format|printf)\s*\(\s*"[^"\n]*\b(SELECT|INSERT|UPDATE|DELETE|WHERE|VALUES)\b)rx");
    std::vector<std::string> found;
    std::size_t number = 0;
    std::string line;
    for (std::size_t begin = 0; begin < text.size(); begin += line.size() + 1) {
        const std::size_t end = text.find('\n', begin);
        line = text.substr(begin, end == std::string::npos ? std::string::npos : end - begin);
        ++number;
        if ((!is_sqlite_wrapper && std::regex_search(line, raw_api)) ||
            std::regex_search(line, keyword_literal_joined) || std::regex_search(line, formatted))
            found.push_back(std::to_string(number) + ": " + line);
        if (end == std::string::npos) break;
    }
    return found;
}

} // namespace

TEST_CASE("the scan finds SQL built from strings") {
    CHECK(sql_built_at_run_time(
              "auto s = db.prepare(std::string(\"SELECT * FROM t WHERE a = '\") + name + \"'\");",
              false)
              .size() == 1);
    CHECK(sql_built_at_run_time("q = \"DELETE FROM t WHERE id = \" + std::to_string(id);", false)
              .size() == 1);
    CHECK(sql_built_at_run_time("fmt::format(\"UPDATE t SET a = {}\", a);", false).size() == 1);
    CHECK(sql_built_at_run_time("sqlite3_exec(db, text.c_str(), 0, 0, 0);", false).size() == 1);
    CHECK(sql_built_at_run_time("db.prepare(\"SELECT a FROM t WHERE b = ?\").bind(1, b);", false)
              .empty());
    CHECK(sql_built_at_run_time("std::string s = \"selected \" + name;", false).empty());
}

TEST_CASE("no source builds SQL from strings; kb::Sql takes constants only") {
    std::size_t scanned = 0;
    for (const char* folder : {"kb", "apps", "engine", "rules", "grammar", "bench"}) {
        for (const auto& entry :
             fs::recursive_directory_iterator(fs::path(RAPPORT_SOURCE_DIR) / folder)) {
            const auto ext = entry.path().extension();
            if (ext != ".cpp" && ext != ".hpp") continue;
            std::ifstream in(entry.path());
            const std::string text((std::istreambuf_iterator<char>(in)), {});
            const bool wrapper = entry.path().filename() == "sqlite.cpp";
            const auto found = sql_built_at_run_time(text, wrapper);
            INFO(entry.path().string());
            for (const auto& line : found)
                INFO(line);
            CHECK(found.empty());
            ++scanned;
        }
    }
    CHECK(scanned > 50);
    std::ifstream in(fs::path(RAPPORT_SOURCE_DIR) / "kb" / "sqlite.hpp");
    const std::string header((std::istreambuf_iterator<char>(in)), {});
    CHECK(header.find("consteval Sql(const char* text)") != std::string::npos);
}
