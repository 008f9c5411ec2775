#include "engine/robot.hpp"

#include "engine/planner.hpp"
#include "grammar/printer.hpp"
#include "grammar/reader.hpp"
#include "rules/limits.hpp"

namespace rapport {

std::optional<Robot> Robot::load(const std::string& domain_file,
                                 const std::vector<std::string>& rule_files,
                                 Diagnostics& diagnostics, engine::Combine combine) {
    const auto source = grammar::load_source(domain_file, diagnostics);
    auto domain = source ? grammar::read_domain(*source, diagnostics) : std::nullopt;
    if (!domain) return std::nullopt;
    Robot robot;
    robot.domain_ = std::make_shared<const Domain>(std::move(*domain));
    robot.combine_ = combine;
    bool ok = true;
    for (std::size_t i = 0; i < rule_files.size(); ++i) {
        const auto file = grammar::load_source(rule_files[i], diagnostics);
        auto rules = file ? grammar::read_rules(*file, *robot.domain_, diagnostics) : std::nullopt;
        if (!rules) {
            ok = false;
            continue;
        }
        if (i > 0 && rules->activity != robot.rules_.activity) {
            diagnostics.add_file(Severity::error, rule_files[i],
                                 "rules for another activity than the first file's");
            ok = false;
            continue;
        }
        robot.rules_.activity = rules->activity;
        for (auto& s : rules->statements)
            robot.rules_.statements.push_back(std::move(s));
    }
    if (!ok) return std::nullopt;
    return robot;
}

Decision Robot::decide(const std::map<std::string, std::string>& given,
                       const std::string& phase_name) const {
    const Schema schema(*domain_, rules_.activity);
    Situation situation(schema.size());
    for (std::size_t i = 0; i < schema.size(); ++i) {
        const Attribute& a = schema.attribute(i);
        const auto it = given.find(a.name);
        if (it == given.end())
            throw std::invalid_argument("no value for attribute '" + a.name + "'");
        const auto v = a.value_index(it->second);
        if (!v)
            throw std::invalid_argument("unknown value '" + it->second + "' for attribute '" +
                                        a.name + "'");
        situation[i] = static_cast<std::uint8_t>(*v);
    }
    for (const auto& [name, value] : given)
        if (!schema.find(name)) throw std::invalid_argument("unknown attribute '" + name + "'");
    const auto phase = schema.activity().phase_index(phase_name);
    if (!phase) throw std::invalid_argument("unknown phase '" + phase_name + "'");
    const auto plan = engine::plan_situation(schema, rules_, situation, combine_, default_discount);
    const auto& pp = plan.phases[*phase];
    Decision d;
    if (pp.best.empty()) return d;
    for (const std::size_t a : pp.best)
        d.ties.push_back(schema.activity().actions[a].name);
    d.action = d.ties.front();
    for (std::size_t k = 0; k < pp.actions.size(); ++k) {
        if (pp.actions[k].action != pp.best.front()) continue;
        d.reward = pp.actions[k].reward;
        d.q = pp.q[k];
        d.why = pp.actions[k].decided.empty()
                    ? "no rule matched: the default reward 0"
                    : grammar::print_statement(*pp.actions[k].decided.front(), schema);
    }
    return d;
}

} // namespace rapport
