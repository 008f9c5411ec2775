// Replays inputs through a fuzz target's body: `fuzz_replay TARGET FILE_OR_FOLDER...`. The
// suite runs it on the seed corpus and on every case the fuzzers once found.
#include "tests/fuzz/fuzz.hpp"

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

namespace fs = std::filesystem;

int main(int argc, char** argv) {
    if (argc < 3) {
        std::fprintf(stderr, "usage: fuzz_replay domain|rules|traces FILE_OR_FOLDER...\n");
        return 2;
    }
    int (*target)(const std::uint8_t*, std::size_t) =
        std::strcmp(argv[1], "domain") == 0   ? rapport::fuzz::domain
        : std::strcmp(argv[1], "rules") == 0  ? rapport::fuzz::rules
        : std::strcmp(argv[1], "traces") == 0 ? rapport::fuzz::traces
                                              : nullptr;
    if (!target) {
        std::fprintf(stderr, "fuzz_replay: unknown target '%s'\n", argv[1]);
        return 2;
    }
    std::vector<fs::path> files;
    for (int i = 2; i < argc; ++i) {
        if (fs::is_directory(argv[i])) {
            for (const auto& entry : fs::recursive_directory_iterator(argv[i]))
                if (entry.is_regular_file()) files.push_back(entry.path());
        } else {
            files.emplace_back(argv[i]);
        }
    }
    for (const auto& file : files) {
        std::ifstream in(file, std::ios::binary);
        const std::string data((std::istreambuf_iterator<char>(in)), {});
        target(reinterpret_cast<const std::uint8_t*>(data.data()), data.size());
    }
    std::printf("fuzz_replay %s: %zu inputs, no crash\n", argv[1], files.size());
    return 0;
}
