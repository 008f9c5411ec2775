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

namespace rapport::grammar {

namespace {

struct StatementSyntax {
    StatementKind kind;
    ast::Important important; // kind == important
    ast::Reward reward;       // kind == reward
    ast::Guarded guarded;     // kind == forbid or like
    ast::After after;         // kind == after

    const ast::Identifier& action() const {
        return kind == StatementKind::important ? important.action
               : kind == StatementKind::reward  ? reward.action
               : kind == StatementKind::after   ? after.action
                                                : guarded.action;
    }
    const x3::position_tagged& node() const {
        return kind == StatementKind::important ? static_cast<const x3::position_tagged&>(important)
               : kind == StatementKind::reward  ? static_cast<const x3::position_tagged&>(reward)
               : kind == StatementKind::after   ? static_cast<const x3::position_tagged&>(after)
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
    driver.recover({"important", "reward", "forbid", "like", "after", "rules"});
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
        } else if (word == "after") {
            s.kind = StatementKind::after;
            ok = driver.parse(after_statement(), s.after);
        } else if (word == "rules") {
            driver.expected(driver.offset(),
                            "a statement: a rule file holds one 'rules for' header");
        } else {
            driver.expected(driver.offset(), "'important', 'reward', 'forbid', 'like' or 'after'");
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
    case StatementKind::after:
        return "after";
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
        std::vector<std::size_t> syntax_of; // per lowered statement, its syntax statement
        syntax_of.reserve(syntax.statements.size());
        SchemaLowering names(*this, domain_, schema);
        base.statements.reserve(syntax.statements.size());
        for (const auto& s : syntax.statements) {
            Statement out;
            out.kind = s.kind;
            out.origin = {source.file().name, source.line_of(span(s.node()).begin) + 1};
            const auto action = names.action_index(s.action());
            bool valid = action.has_value();
            if (s.kind == StatementKind::important) {
                out.attributes = important_attributes(s.important, schema);
            } else if (s.kind == StatementKind::after) {
                const auto lowered = names.after(s.after);
                valid = valid && lowered;
                if (lowered) {
                    out.condition = lowered->condition;
                    out.effects = lowered->effects;
                }
            } else {
                const auto c = names.condition(s.condition());
                valid = valid && c;
                out.condition = c ? std::move(*c) : Condition::any(schema);
            }
            if (s.kind == StatementKind::reward)
                out.value = unit_value(s.reward.value, "reward value").value_or(0);
            if (!valid) continue; // a repetition is only worth reporting between valid rules
            out.action = *action;
            syntax_of.push_back(static_cast<std::size_t>(&s - syntax.statements.data()));
            base.statements.push_back(std::move(out));
        }
        report_repetitions(syntax, base, syntax_of, schema);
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
    // Two statements of one kind for one action with the same condition (any two `important`
    // for one action) are neighbours in canonical order, which a rule file usually has already:
    // no map of keys, and no sort unless needed. The first in the file is kept; the others are
    // reported in file order.
    void report_repetitions(const RulesSyntax& syntax, const RuleBase& base,
                            const std::vector<std::size_t>& syntax_of, const Schema& schema) {
        const auto& st = base.statements;
        std::vector<std::size_t> order(st.size());
        for (std::size_t i = 0; i < order.size(); ++i)
            order[i] = i;
        auto less = [&](std::size_t a, std::size_t b) {
            return canonical_less(schema, st[a], st[b]);
        };
        if (!std::is_sorted(order.begin(), order.end(), less))
            std::stable_sort(order.begin(), order.end(), less);
        auto same = [&](const Statement& a, const Statement& b) {
            return a.kind == b.kind && a.action == b.action &&
                   (a.kind == StatementKind::important || a.condition == b.condition);
        };
        std::vector<std::pair<std::size_t, std::size_t>> repeated; // (statement, its first)
        for (std::size_t begin = 0, end; begin < order.size(); begin = end) {
            std::size_t first = order[begin];
            for (end = begin + 1; end < order.size() && same(st[order[begin]], st[order[end]]);
                 ++end)
                first = std::min(first, order[end]);
            for (std::size_t k = begin; k < end; ++k)
                if (order[k] != first) repeated.emplace_back(order[k], first);
        }
        std::sort(repeated.begin(), repeated.end());
        for (const auto& [i, first] : repeated) {
            const auto& s = syntax.statements[syntax_of[i]];
            error(s.node(),
                  std::string("repeated ") + kind_name(s.kind) + " for action '" + s.action().name +
                      (s.kind == StatementKind::important ? "'" : "' with the same condition") +
                      " (line " + std::to_string(st[first].origin.line) + ")");
        }
    }

    std::vector<std::size_t> important_attributes(const ast::Important& s, const Schema& schema) {
        std::vector<bool> named(schema.size(), false);
        for (const auto& a : s.attributes) {
            const auto i = SchemaLowering(*this, domain_, schema).attribute_index(a);
            if (!i) continue;
            if (named[*i]) error(a, "attribute '" + a.name + "' listed twice");
            named[*i] = true;
        }
        std::vector<std::size_t> out;
        for (std::size_t i = 0; i < named.size(); ++i)
            if (named[i]) out.push_back(i);
        return out;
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
