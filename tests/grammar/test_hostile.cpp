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

TEST_CASE("an activity of more phases than the planner's limit") {
    const auto domain_of = [](std::size_t phases) {
        std::string text = "profile { age: child | adult }\nfeedback { yes = +1 }\nactivity a {\n";
        for (std::size_t p = 0; p < phases; ++p)
            text += " phase p" + std::to_string(p) + ": a" + std::to_string(p) + "\n";
        return text + "}\n";
    };
    CHECK(first_error(domain_of(max_phases_per_activity), false).empty());
    Diagnostics d;
    CHECK_FALSE(grammar::read_domain({"h.domain", domain_of(50'000)}, d).has_value());
    REQUIRE(d.items().size() == 1);
    CHECK(d.items().front().message == "activity 'a' has more than 1000 phases; the limit is 1000");
    CHECK(d.items().front().line == 4 + max_phases_per_activity);
    CHECK(d.items().front().column == 8);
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
          "number 1e400 is outside [-1, 1]; write numbers as plain decimals, without an exponent");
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

TEST_CASE("comments hold UTF-8 text only") {
    CHECK(first_error("rules for a\nlike go # \xF0\x9F\xA4\x96 \xE4\xB8\xAD \xC3\xA9\n", true) ==
          "");
    const std::string not_utf8 = " in a comment is not UTF-8 text; save the file as UTF-8";
    CHECK(first_error("rules for a\nlike go # caf\xE9\n", true) == "byte 0xE9" + not_utf8);
    CHECK(first_error("rules for a\nlike go # \xC0\xAF overlong\n", true) ==
          "byte 0xC0" + not_utf8);
    CHECK(first_error("rules for a\nlike go # \xED\xA0\x80 surrogate\n", true) ==
          "byte 0xED" + not_utf8);
    CHECK(first_error("rules for a\nlike go # \xF4\x90\x80\x80 past U+10FFFF\n", true) ==
          "byte 0xF4" + not_utf8);
    CHECK(first_error("rules for a\nlike go # \x80 stray\n", true) == "byte 0x80" + not_utf8);
    CHECK(first_error("rules for a\nlike go # cut short \xE2\x9C", true) == "byte 0xE2" + not_utf8);
    CHECK(first_error("rules for a\nlike go # cut short \xE2\x9C\nlike stop", true) ==
          "byte 0xE2" + not_utf8);
    CHECK(first_error(std::string("rules for a\nlike go # a NUL \0 here\n", 29), true) ==
          "unexpected byte 0x00 in a comment; this is not a text file");
    CHECK(first_error("rules for a\nlike go # \x1B[2J clears the screen\n", true) ==
          "unexpected byte 0x1B in a comment; this is not a text file");
    CHECK(first_error("rules for a\nlike go # \x7F\n", true) ==
          "unexpected byte 0x7F in a comment; this is not a text file");
    CHECK(first_error("rules for a\nlike go \x7F\n", true) ==
          "unexpected byte 0x7F; this is not a text file");
    CHECK(first_error(std::string(world) + "# \xFF\n", false) == "byte 0xFF" + not_utf8);
    // Where: the byte's own line and column.
    Diagnostics d;
    CHECK_FALSE(grammar::read_rules(
        {"c.rules", "rules for a\n\nlike go  # ok \xC3\xA9, not \xE9\n"}, the_domain(), d));
    REQUIRE(d.items().size() == 1);
    CHECK(d.items().front().line == 3);
    CHECK(d.items().front().column == 23); // in bytes
}

TEST_CASE("numbers with an exponent, probabilities and their sum") {
    CHECK(first_error("rules for a reward go => 1e308", true) ==
          "number 1e308 is outside [-1, 1]; write numbers as plain decimals, without an exponent");
    CHECK(
        first_error("rules for a reward go => -2.5E+2", true) ==
        "number -2.5E+2 is outside [-1, 1]; write numbers as plain decimals, without an exponent");
    CHECK(first_error("rules for a reward go => 1e-3", true) ==
          "number 1e-3 has an exponent; write it as a plain decimal (0.001)");
    CHECK(first_error("rules for a reward go => -5e-1", true) ==
          "number -5e-1 has an exponent; write it as a plain decimal (-0.5)");
    CHECK(first_error("rules for a reward go => 1e5x", true) == "expected a number, found '1e5x'");
    CHECK(first_error("rules for a after go: noise = low 1.5 | high 0", true) ==
          "probability 1.5 is outside [0, 1]");
    CHECK(first_error("rules for a after go: noise = low -0.5 | high 1", true) ==
          "probability -0.5 is outside [0, 1]");
    CHECK(first_error("rules for a after go: noise = low 5e-1 | high 0.5", true) ==
          "number 5e-1 has an exponent; write it as a plain decimal (0.5)");
    CHECK(first_error("rules for a after go: noise = low 0.4 | high 0.5", true) ==
          "the probabilities of 'noise' sum to 0.9, not 1");
    // Off by more than the tolerance (1e-9), yet "1" to six digits.
    CHECK(first_error("rules for a after go: noise = low 0.4999999 | high 0.5", true) ==
          "the probabilities of 'noise' sum to 0.9999999, not 1");
    CHECK(first_error("rules for a after go: noise = low 0.499999998 | high 0.5", true) ==
          "the probabilities of 'noise' sum to 0.999999998, not 1");
    CHECK(first_error("rules for a after go: noise = low 0.4999999999 | high 0.5", true) == "");
    CHECK(first_error(std::string(world).replace(std::string(world).find("+1"), 2, "1e1"), false) ==
          "number 1e1 is outside [-1, 1]; write numbers as plain decimals, without an exponent");
}

TEST_CASE("past 100 errors, a note says that the rest are not shown") {
    std::string rules = "rules for a\n";
    std::string domain = "profile { age: child | adult }\nfeedback { yes = +1 no = -1 }\n";
    for (int i = 0; i < 500; ++i) {
        rules += "like no_such_action_" + std::to_string(i) + "\n";
        domain += "activity b" + std::to_string(i) + " { context { } phase p: go | go }\n";
    }
    for (const bool as_rules : {true, false}) {
        CAPTURE(as_rules);
        Diagnostics d;
        if (as_rules)
            CHECK_FALSE(grammar::read_rules({"m.rules", rules}, the_domain(), d));
        else
            CHECK_FALSE(grammar::read_domain({"m.domain", domain}, d));
        REQUIRE(d.items().size() == 101);
        CHECK(d.items().back().severity == Severity::note);
        CHECK(d.items().back().message == "too many errors; the rest are not shown");
        CHECK(d.items().back().file == (as_rules ? "m.rules" : "m.domain"));
    }
    // Exactly 100 errors: all of them, and no note.
    std::string hundred = "rules for a\n";
    for (int i = 0; i < 100; ++i)
        hundred += "like no_such_action_" + std::to_string(i) + "\n";
    Diagnostics d;
    CHECK_FALSE(grammar::read_rules({"m.rules", hundred}, the_domain(), d));
    CHECK(d.items().size() == 100);
    CHECK(d.items().back().severity == Severity::error);
}

TEST_CASE("diagnostics show control bytes escaped, the caret under them") {
    Diagnostic d;
    d.file = "f.rules";
    d.line = 2;
    d.column = 7;
    d.length = 1;
    d.message = std::string("unknown action 'a\0b\x1B'", 21);
    d.source_line = std::string("a\0\tb\xC3\xA9 \xFF c", 10);
    d.caret_at = 9; // the 'c'
    CHECK(render(d) == "f.rules:2:7: error: unknown action 'a\\x00b\\x1b'\n"
                       "    a\\x00\tb\xC3\xA9 \\xff c\n"
                       "         \t        ^\n");
    // The caret and its tildes under an escaped byte take its width.
    d.source_line = std::string("ab\0cd", 5);
    d.caret_at = 2;
    d.length = 2;
    CHECK(render(d).ends_with("    ab\\x00cd\n      ^~~~~\n"));
}
