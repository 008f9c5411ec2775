// Hostile input gets a diagnostic, never a crash, a hang or unbounded memory.
#include "grammar/limits.hpp"
#include "grammar/printer.hpp"
#include "grammar/reader.hpp"

#include <doctest/doctest.h>

#include <random>

using namespace rapport;

namespace {

const char* const world = "profile { age: child | adult }\nfeedback { yes = +1 no = -1 }\n"
                          "activity a {\n context { noise: low | high }\n phase p: go | stop\n}\n";

Domain the_domain() {
    Diagnostics d;
    auto domain = grammar::read_domain({"w.domain", world}, d);
    REQUIRE(domain);
    return *domain;
}

// Reads `text` both as a domain and as a rule file; returns the first error message.
std::string first_error(const std::string& text, bool as_rules) {
    Diagnostics d;
    const Domain domain = the_domain();
    const bool ok = as_rules ? grammar::read_rules({"h.rules", text}, domain, d).has_value()
                             : grammar::read_domain({"h.domain", text}, d).has_value();
    if (ok) return "";
    REQUIRE(d.has_errors());
    for (const auto& item : d.items())
        REQUIRE(item.source_line.size() < 300);
    return d.items().front().message;
}

} // namespace

TEST_CASE("empty files") {
    CHECK(first_error("", true) == "expected 'rules for ACTIVITY', but the file ends here");
    CHECK(first_error("", false) ==
          "the domain declares no feedback block; learning needs feedback values");
    CHECK(first_error("   \n# only a comment\n", true) ==
          "expected 'rules for ACTIVITY', but the file ends here");
}

TEST_CASE("binary junk") {
    std::mt19937 rng(1);
    std::string junk;
    for (int i = 0; i < 4096; ++i)
        junk += static_cast<char>(rng() & 0xFF);
    CHECK(first_error(junk, true).starts_with("unexpected byte"));
    CHECK(first_error(junk, false).starts_with("unexpected byte"));
    std::string ascii_junk;
    for (int i = 0; i < 100000; ++i)
        ascii_junk += static_cast<char>(' ' + rng() % 95);
    CHECK_FALSE(first_error(ascii_junk, true).empty());
    CHECK_FALSE(first_error(ascii_junk, false).empty());
}

TEST_CASE("a 1 MB identifier") {
    const std::string name(1 << 20, 'x');
    CHECK(first_error("rules for a like " + name, true) ==
          "name is 1048576 bytes long; the limit is 256");
    CHECK(first_error("rules for " + name, true).starts_with("unknown activity"));
    CHECK(first_error(std::string(world) + "activity " + name + " { phase p: go }", false) ==
          "name is 1048576 bytes long; the limit is 256");
}

TEST_CASE("a condition of 10,000 tests") {
    std::string text = "rules for a\nlike go when age = child";
    for (int i = 1; i < 10000; ++i)
        text += " and noise = low";
    Diagnostics d;
    const Domain domain = the_domain();
    CHECK_FALSE(grammar::read_rules({"h.rules", text}, domain, d));
    CHECK(d.items().front().message ==
          "attribute 'noise' is tested twice in this condition (column 30)");
    CHECK(d.items().size() == 101); // capped, with a closing note
    CHECK(d.items().back().message == "too many errors; the rest are not shown");
}

TEST_CASE("an unterminated block and deep nesting") {
    CHECK(first_error("profile { age: child", false) == "expected '}', but the file ends here");
    CHECK(first_error(std::string(world) + "activity b {", false) ==
          "expected '}', but the file ends here");
    const std::string deep(200000, '{');
    CHECK(first_error("profile " + deep, false) == "expected '}', found '{'");
    CHECK(first_error("rules for a like go when " + deep, true) ==
          "expected a condition, found '{'");
    std::string nested = "rules for a like go when age in ";
    for (int i = 0; i < 100000; ++i)
        nested += "{";
    CHECK(first_error(nested, true) == "expected an identifier, found '{'");
}

TEST_CASE("line ends, byte-order mark, tabs and UTF-8") {
    CHECK(first_error("\xEF\xBB\xBFrules for a\r\n\tlike go\twhen age = child\r\n", true) == "");
    CHECK(first_error("rules for a\nlike go # caf\xC3\xA9 \xE2\x9C\x93\n", true) == "");
    CHECK(first_error("rules for a\nlike caf\xC3\xA9\n", true) ==
          "unexpected byte 0xC3; only comments may hold text beyond ASCII");
    CHECK(first_error("rules for a\nlike go when age = \xFF\n", true) ==
          "unexpected byte 0xFF; only comments may hold text beyond ASCII");
    CHECK(first_error(std::string("rules for a\0 like go", 20), true) ==
          "unexpected byte 0x00; this is not a text file");
}

TEST_CASE("positions and comments after a byte-order mark, CR LF and a last line without end") {
    const Domain domain = the_domain();
    const std::string head = "\xEF\xBB\xBF# head \r\nrules for a\r\n\r\nlike go # why  \r\n";
    Diagnostics d;
    CHECK_FALSE(grammar::read_rules({"p.rules", head + "like  nothing"}, domain, d));
    REQUIRE(d.items().size() == 1);
    CHECK(d.items().front().line == 5);
    CHECK(d.items().front().column == 7);
    CHECK(d.items().front().source_line == "like  nothing");
    // Comments keep their text, without the spaces and CR that end their line.
    Diagnostics ok;
    const auto rules = grammar::read_rules({"p.rules", head + "like stop # last"}, domain, ok);
    REQUIRE(rules);
    CHECK(grammar::print_rules(*rules, domain) ==
          "# head\nrules for a\n\nlike go  # why\nlike stop  # last\n");
}

TEST_CASE("numbers out of range or malformed") {
    CHECK(first_error("rules for a reward go => 1e400", true) ==
          "expected a number, found '1e400'");
    CHECK(first_error("rules for a reward go => " + std::string(400, '9'), true) ==
          "reward value 99999999999999999999... is outside [-1, 1]");
    CHECK(first_error("rules for a reward go => 0." + std::string(400, '0') + "1", true) == "");
    CHECK(first_error("rules for a reward go => 1.", true) == "expected a number, found '1'");
    CHECK(first_error("rules for a reward go => -1.0000001", true) ==
          "reward value -1.0000001 is outside [-1, 1]");
}

TEST_CASE("oversized files are refused before parsing") {
    std::string big(grammar::max_file_bytes + 1, ' ');
    CHECK(first_error(big, true) == "file is larger than the limit of 64 MiB");
}
