// Rule files: parsing statement by statement, then lowering against the domain with the
// checks of DESIGN §3 and the foundation issue (unknown names with a did-you-mean, repeated
// attributes and rules, values outside [-1, 1]).
#include "grammar/attach_comments.hpp"
#include "grammar/limits.hpp"
#include "grammar/lowering.hpp"
#include "grammar/parse_driver.hpp"
#include "grammar/reader.hpp"
#include "grammar/rules_grammar.hpp"
#include "rules/suggest.hpp"

#include <map>
#include <tuple>

namespace rapport::grammar {

namespace {

struct StatementSyntax {
    StatementKind kind;
    ast::Important important; // kind == important
    ast::Reward reward;       // kind == reward
    ast::Guarded guarded;     // kind == forbid or like

    const ast::Identifier& action() const {
        return kind == StatementKind::important ? important.action
               : kind == StatementKind::reward  ? reward.action
                                                : guarded.action;
    }
    const x3::position_tagged& node() const {
        return kind == StatementKind::important ? static_cast<const x3::position_tagged&>(important)
               : kind == StatementKind::reward  ? static_cast<const x3::position_tagged&>(reward)
                                                : static_cast<const x3::position_tagged&>(guarded);
    }
    const boost::optional<ast::Condition>& condition() const {
        return kind == StatementKind::reward ? reward.condition : guarded.condition;
    }
};

struct RulesSyntax {
    std::optional<ast::Header> header;
    std::vector<StatementSyntax> statements;
};

void recover_at_statement(ParseDriver& driver) {
    driver.recover({"important", "reward", "forbid", "like", "rules"});
}

RulesSyntax parse_rules_syntax(ParseDriver& driver) {
    RulesSyntax syntax;
    if (driver.at_end()) {
        driver.expected(driver.offset(), "'rules for ACTIVITY'");
        return syntax;
    }
    if (driver.next_word() == "rules") {
        if (!driver.parse(header_statement(), syntax.header.emplace())) {
            syntax.header.reset();
            recover_at_statement(driver);
        }
    } else {
        driver.expected(driver.offset(), "'rules for ACTIVITY' at the start of a rule file");
        recover_at_statement(driver);
    }
    while (!driver.at_end() && !driver.diagnostics().full()) {
        if (syntax.statements.size() >= max_statements) {
            driver.expected(driver.offset(), "the end of the file: a rule file holds at most " +
                                                 std::to_string(max_statements) + " statements");
            break;
        }
        const std::string_view word = driver.next_word();
        StatementSyntax s{};
        bool ok = false;
        if (word == "important") {
            s.kind = StatementKind::important;
            ok = driver.parse(important_statement(), s.important);
        } else if (word == "reward") {
            s.kind = StatementKind::reward;
            ok = driver.parse(reward_statement(), s.reward);
        } else if (word == "forbid") {
            s.kind = StatementKind::forbid;
            ok = driver.parse(forbid_statement(), s.guarded);
        } else if (word == "like") {
            s.kind = StatementKind::like;
            ok = driver.parse(like_statement(), s.guarded);
        } else if (word == "rules") {
            driver.expected(driver.offset(),
                            "a statement: a rule file holds one 'rules for' header");
        } else {
            driver.expected(driver.offset(), "'important', 'reward', 'forbid' or 'like'");
        }
        if (ok) {
            syntax.statements.push_back(std::move(s));
        } else {
            recover_at_statement(driver);
        }
    }
    return syntax;
}

const char* kind_name(StatementKind k) {
    switch (k) {
    case StatementKind::important:
        return "important";
    case StatementKind::forbid:
        return "forbid";
    case StatementKind::reward:
        return "reward";
    case StatementKind::like:
        return "like";
    }
    return "";
}

class RulesLowering : public Lowering {
public:
    RulesLowering(const SourceText& source, const Positions& positions, Diagnostics& diagnostics,
                  const Domain& domain)
        : Lowering(source, positions, diagnostics)
        , domain_(domain) {}

    std::optional<std::size_t> activity(const ast::Identifier& name) {
        if (auto i = domain_.activity_index(name.name)) return i;
        std::vector<std::string_view> names;
        for (const auto& a : domain_.activities)
            names.push_back(a.name);
        error(name, "unknown activity '" + name.name + "'" + did_you_mean(name.name, names));
        return std::nullopt;
    }

    RuleBase lower(const RulesSyntax& syntax, const Schema& schema) {
        RuleBase base;
        base.activity = schema.activity_index();
        std::map<std::tuple<StatementKind, std::size_t, std::vector<ValueMask>>, std::uint32_t>
            seen;
        for (const auto& s : syntax.statements) {
            Statement out;
            out.kind = s.kind;
            out.origin = {source.file().name, source.line_of(span(s.node()).begin) + 1};
            const auto action = action_index(s.action(), schema);
            bool valid = action.has_value();
            if (s.kind == StatementKind::important) {
                out.attributes = important_attributes(s.important, schema);
            } else {
                const auto c = condition(s.condition(), schema);
                valid = valid && c;
                out.condition = c.value_or(Condition::any(schema));
            }
            if (s.kind == StatementKind::reward)
                out.value = unit_value(s.reward.value, "reward value").value_or(0);
            if (!valid) continue; // a repetition is only worth reporting between valid rules
            out.action = *action;
            std::vector<ValueMask> key;
            for (std::size_t i = 0; i < out.condition.size(); ++i)
                key.push_back(out.condition.mask(i));
            const auto [it, fresh] =
                seen.emplace(std::make_tuple(s.kind, out.action, key), out.origin.line);
            if (!fresh) {
                error(s.node(),
                      std::string("repeated ") + kind_name(s.kind) + " for action '" +
                          s.action().name +
                          (s.kind == StatementKind::important ? "'" : "' with the same condition") +
                          " (line " + std::to_string(it->second) + ")");
            }
            base.statements.push_back(std::move(out));
        }
        return base;
    }

    std::vector<CommentNode> comment_tree(const RulesSyntax& syntax, RuleBase& base) const {
        std::vector<CommentNode> top;
        top.push_back({span(*syntax.header), &base.header_comments, nullptr, {}});
        for (std::size_t i = 0; i < syntax.statements.size(); ++i)
            top.push_back(
                {span(syntax.statements[i].node()), &base.statements[i].comments, nullptr, {}});
        return top;
    }

private:
    std::optional<std::size_t> action_index(const ast::Identifier& name, const Schema& schema) {
        const Activity& activity = schema.activity();
        if (auto i = activity.action_index(name.name)) return i;
        std::vector<std::string_view> names;
        for (const auto& a : activity.actions)
            names.push_back(a.name);
        if (check_name(name))
            error(name, "unknown action '" + name.name + "' of activity '" + activity.name + "'" +
                            did_you_mean(name.name, names));
        return std::nullopt;
    }

    std::optional<std::size_t> attribute_index(const ast::Identifier& name, const Schema& schema) {
        if (auto i = schema.find(name.name)) return i;
        if (!check_name(name)) return std::nullopt;
        for (const auto& other : domain_.activities) {
            if (&other == &schema.activity()) continue;
            for (const auto& a : other.context)
                if (a.name == name.name) {
                    error(name, "attribute '" + name.name +
                                    "' belongs to the context of activity '" + other.name +
                                    "', not of '" + schema.activity().name + "'");
                    return std::nullopt;
                }
        }
        std::vector<std::string_view> names;
        for (std::size_t i = 0; i < schema.size(); ++i)
            names.push_back(schema.attribute(i).name);
        error(name, "unknown attribute '" + name.name + "'" + did_you_mean(name.name, names));
        return std::nullopt;
    }

    std::optional<std::size_t> value_index(const ast::Identifier& value,
                                           const Attribute& attribute) {
        if (auto v = attribute.value_index(value.name)) return v;
        if (!check_name(value)) return std::nullopt;
        std::vector<std::string_view> names(attribute.values.begin(), attribute.values.end());
        error(value, "unknown value '" + value.name + "' for attribute '" + attribute.name + "'" +
                         did_you_mean(value.name, names));
        return std::nullopt;
    }

    std::vector<std::size_t> important_attributes(const ast::Important& s, const Schema& schema) {
        std::vector<bool> named(schema.size(), false);
        for (const auto& a : s.attributes) {
            const auto i = attribute_index(a, schema);
            if (!i) continue;
            if (named[*i]) error(a, "attribute '" + a.name + "' listed twice");
            named[*i] = true;
        }
        std::vector<std::size_t> out;
        for (std::size_t i = 0; i < named.size(); ++i)
            if (named[i]) out.push_back(i);
        return out;
    }

    std::optional<Condition> condition(const boost::optional<ast::Condition>& tests,
                                       const Schema& schema) {
        Condition c = Condition::any(schema);
        if (!tests) return c;
        std::vector<const ast::Test*> tested(schema.size(), nullptr);
        bool ok = true;
        for (const auto& t : *tests) {
            const auto i = attribute_index(t.attribute, schema);
            if (!i) {
                ok = false;
                continue;
            }
            if (tested[*i]) {
                error(t.attribute, "attribute '" + t.attribute.name +
                                       "' is tested twice in this condition (column " +
                                       std::to_string(source.column_of(span(*tested[*i]).begin)) +
                                       ")");
                ok = false;
                continue;
            }
            tested[*i] = &t;
            const Attribute& attribute = schema.attribute(*i);
            ValueMask mask = 0;
            for (const auto& v : t.rhs.values) {
                const auto value = value_index(v, attribute);
                if (!value) {
                    ok = false;
                    continue;
                }
                const ValueMask bit = ValueMask{1} << *value;
                if (mask & bit) {
                    error(v, "value '" + v.name + "' listed twice");
                    ok = false;
                }
                mask |= bit;
            }
            if (t.rhs.op == ast::TestOp::not_equal)
                mask = full_mask(attribute.values.size()) & ~mask;
            if (mask == 0 && ok) {
                error(t, "'" + t.attribute.name + " != " + t.rhs.values.front().name +
                             "' allows no value: '" + attribute.name + "' has no other value");
                ok = false;
            }
            c.set_mask(*i, mask);
        }
        return ok ? std::optional<Condition>(c) : std::nullopt;
    }

    const Domain& domain_;
};

} // namespace

std::optional<RuleBase> read_rules(const SourceFile& file, const Domain& domain,
                                   Diagnostics& diagnostics) {
    const SourceText source(file);
    if (!source.check(diagnostics)) return std::nullopt;
    const std::size_t errors_before = diagnostics.error_count();
    const DiagnosticsInOrder in_order(diagnostics);
    ParseDriver driver(source, diagnostics);
    const RulesSyntax syntax = parse_rules_syntax(driver);
    RulesLowering lowering(source, driver.positions(), diagnostics, domain);
    // Name errors are worth reporting even when some statement did not parse.
    const auto activity = syntax.header ? lowering.activity(syntax.header->activity) : std::nullopt;
    if (!activity) return std::nullopt;
    const Schema schema(domain, *activity);
    RuleBase base = lowering.lower(syntax, schema);
    if (lowering.failed || diagnostics.error_count() > errors_before) return std::nullopt;
    auto tree = lowering.comment_tree(syntax, base);
    attach_comments(source, tree, base.end_comments);
    base.normalize(schema);
    return base;
}

} // namespace rapport::grammar
