// Golden cases: every `NAME.rules` and `NAME.domain` of golden/ (rule files are read against
// golden/world.domain) gives exactly `NAME.expect`: the canonical print when the file is
// valid, else every diagnostic as the user sees it. RAPPORT_UPDATE_GOLDEN=1 rewrites them.
#include "grammar/printer.hpp"
#include "grammar/reader.hpp"

#include <doctest/doctest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

using namespace rapport;
namespace fs = std::filesystem;

namespace {

std::string slurp(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
}

std::string outcome(const fs::path& input, const Domain& world) {
    Diagnostics d;
    const SourceFile file{input.filename().string(), slurp(input)};
    std::string out;
    if (input.extension() == ".domain") {
        if (const auto domain = grammar::read_domain(file, d)) out = grammar::print_domain(*domain);
    } else {
        if (const auto rules = grammar::read_rules(file, world, d))
            out = grammar::print_rules(*rules, world);
    }
    for (const auto& item : d.items())
        out += render(item);
    return out;
}

} // namespace

TEST_CASE("golden parse, print and diagnostics cases") {
    const fs::path dir = fs::path(RAPPORT_SOURCE_DIR) / "tests/grammar/golden";
    Diagnostics d;
    const auto world = grammar::read_domain({"world.domain", slurp(dir / "world.domain")}, d);
    REQUIRE(world);
    const bool update = std::getenv("RAPPORT_UPDATE_GOLDEN") != nullptr;
    int cases = 0;
    for (const auto& entry : fs::directory_iterator(dir)) {
        const fs::path p = entry.path();
        if (p.filename() == "world.domain" ||
            (p.extension() != ".rules" && p.extension() != ".domain"))
            continue;
        ++cases;
        const std::string actual = outcome(p, *world);
        fs::path expect = p;
        expect += ".expect";
        if (update) std::ofstream(expect, std::ios::binary) << actual;
        INFO("case ", p.filename().string());
        REQUIRE(fs::exists(expect));
        CHECK(actual == slurp(expect));
    }
    CHECK(cases >= 30);
}
