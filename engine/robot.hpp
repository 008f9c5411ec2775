// The short public API for a robot's own C++ code: load a domain and rule files, then ask
// "which action now, and why" for a situation.
#pragma once

#include "engine/compiler.hpp"
#include "rules/diagnostic.hpp"
#include "rules/domain.hpp"
#include "rules/rule_base.hpp"

#include <map>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace rapport {

struct Decision {
    std::string action;            // the chosen action ("" when the phase allows none)
    std::vector<std::string> ties; // every equally good action, the chosen one included
    double reward = 0;             // its immediate reward
    double q = 0;                  // its value through the remaining phases
    std::string why;               // the rule that decided its reward, as written
};

class Robot {
public:
    // Reads and checks the files; nullopt with every problem in `diagnostics` otherwise.
    // Throws IoError when a file cannot be read.
    static std::optional<Robot> load(const std::string& domain_file,
                                     const std::vector<std::string>& rule_files,
                                     Diagnostics& diagnostics,
                                     engine::Combine combine = engine::Combine::most_specific);

    const Domain& domain() const { return *domain_; }
    // The best action in `phase` for a situation given as attribute = value for every profile
    // and context attribute. Throws std::invalid_argument naming an unknown or missing name.
    Decision decide(const std::map<std::string, std::string>& situation,
                    const std::string& phase) const;

private:
    std::shared_ptr<const Domain> domain_;
    RuleBase rules_;
    engine::Combine combine_ = engine::Combine::most_specific;
};

} // namespace rapport
