// The bundled example world (examples/video_projection), read once per test that asks for it.
#pragma once

#include "grammar/reader.hpp"

#include <doctest/doctest.h>

#include <fstream>
#include <iterator>
#include <string>

namespace rapport::testing {

struct VideoWorld {
    Domain domain;
    RuleBase users;
    VideoWorld() {
        auto slurp = [](const char* name) {
            std::ifstream in(std::string(RAPPORT_SOURCE_DIR) + "/examples/video_projection/" +
                             name);
            return std::string(std::istreambuf_iterator<char>(in), {});
        };
        Diagnostics d;
        domain = *grammar::read_domain({"video.domain", slurp("video.domain")}, d);
        users = *grammar::read_rules({"users.rules", slurp("users.rules")}, domain, d);
        REQUIRE_FALSE(d.has_errors());
    }
};

} // namespace rapport::testing
