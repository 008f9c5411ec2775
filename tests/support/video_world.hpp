// The bundled example world (examples/video_projection), read once per test that asks for it.
#pragma once

#include "tests/support/read_models.hpp"

namespace rapport::testing {

struct VideoWorld {
    Domain domain = read_domain_file(RAPPORT_SOURCE_DIR "/examples/video_projection/video.domain");
    RuleBase users =
        read_rules_file(RAPPORT_SOURCE_DIR "/examples/video_projection/users.rules", domain);
};

} // namespace rapport::testing
