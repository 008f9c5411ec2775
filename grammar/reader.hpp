// Reading domain and rule files into the rules/ model. Every problem comes back as a
// diagnostic; a model is returned only when the file has no error.
#pragma once

#include "rules/diagnostic.hpp"
#include "rules/domain.hpp"
#include "rules/rule_base.hpp"

#include <optional>
#include <string>

namespace rapport::grammar {

std::optional<Domain> read_domain(const SourceFile& file, Diagnostics& diagnostics);
std::optional<RuleBase> read_rules(const SourceFile& file, const Domain& domain,
                                   Diagnostics& diagnostics);

// Reads a whole file ("-" is standard input). A file over the size limit is a diagnostic;
// a file that cannot be read throws IoError.
std::optional<SourceFile> load_source(const std::string& path, Diagnostics& diagnostics);

} // namespace rapport::grammar
