#include "grammar/limits.hpp"
#include "grammar/reader.hpp"
#include "rules/error.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>

namespace rapport::grammar {

std::optional<SourceFile> load_source(const std::string& path, Diagnostics& diagnostics) {
    SourceFile file{path == "-" ? "<stdin>" : path, {}};
    std::FILE* f = path == "-" ? stdin : std::fopen(path.c_str(), "rb");
    if (!f) {
        throw IoError(path + ": cannot open: " + std::strerror(errno));
    }
    char buffer[1 << 16];
    std::size_t n = 0;
    bool too_large = false;
    while ((n = std::fread(buffer, 1, sizeof buffer, f)) > 0) {
        // Reading stops just past the limit, so a huge input never fills memory.
        if (file.text.size() + n > max_file_bytes + 1) {
            too_large = true;
            break;
        }
        file.text.append(buffer, n);
    }
    const bool failed = std::ferror(f) != 0;
    const int error = errno;
    if (f != stdin) std::fclose(f);
    if (failed) {
        throw IoError(file.name + ": cannot read: " + std::strerror(error));
    }
    if (too_large) {
        diagnostics.add_file(Severity::error, file.name,
                             "file is larger than the limit of " +
                                 std::to_string(max_file_bytes >> 20) + " MiB");
        return std::nullopt;
    }
    return file;
}

} // namespace rapport::grammar
