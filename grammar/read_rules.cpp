// Rule files: each statement lowered against the domain as soon as it is parsed, with the
// checks of docs/formats.md#rule-files and the foundation issue (unknown names with a did-you-mean,
// repeated attributes and rules, values outside [-1, 1]).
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
    const boost::optional<ast::Identifier>& user() const {
        return kind == StatementKind::important ? important.user
               : kind == StatementKind::reward  ? reward.user
               : kind == StatementKind::after   ? after.user
                                                : guarded.user;
    }
};

void recover_at_statement(ParseDriver& driver) {
    driver.recover({"important", "reward", "forbid", "like", "after", "rules", "learned"});
}

// The `rules for ACTIVITY` header; nullopt (and an error) when it is missing or broken.
std::optional<ast::Header> parse_header(ParseDriver& driver) {
    std::optional<ast::Header> header;
    if (driver.at_end()) {
        driver.expected(driver.offset(), "'rules for ACTIVITY'");
        return header;
    }
    if (driver.next_word() == "rules") {
        if (!driver.parse(header_statement(), header.emplace())) {
            header.reset();
            recover_at_statement(driver);
        }
    } else {
        driver.expected(driver.offset(), "'rules for ACTIVITY' at the start of a rule file");
        recover_at_statement(driver);
    }
    return header;
}

// The optional `learned by LEARNER` line right after the header; nullopt when there is none or
// it is broken (then with an error).
std::optional<ast::LearnedBy> parse_learned_by(ParseDriver& driver) {
    std::optional<ast::LearnedBy> learned_by;
    if (driver.at_end() || driver.next_word() != "learned") return learned_by;
    if (!driver.parse(learned_by_statement(), learned_by.emplace())) {
        learned_by.reset();
        recover_at_statement(driver);
    }
    return learned_by;
}

// Parses the statements after the header one by one, handing each to `take` as soon as it is
// parsed: only one statement's syntax tree is held at a time.
template <typename Take>
void parse_statements(ParseDriver& driver, Take take) {
    std::size_t parsed = 0;
    while (!driver.at_end() && !driver.diagnostics().full()) {
        if (parsed >= max_statements) {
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
        } else if (word == "learned") {
            driver.expected(driver.offset(), "a statement: 'learned by' goes once, on the line "
                                             "right after 'rules for ACTIVITY'");
        } else {
            driver.expected(driver.offset(), "'important', 'reward', 'forbid', 'like' or 'after'");
        }
        if (ok) {
            ++parsed;
            take(s);
        } else {
            recover_at_statement(driver);
        }
    }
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

    // The statements that follow are lowered over `schema` (the header's activity).
    void use(const Schema& schema) {
        schema_ = &schema;
        names_.emplace(*this, domain_, schema);
    }

    // The `learned by` line into `base`: the name as written and where it is. Which names are
    // learners is the learn layer's business, not the grammar's.
    void learned_by(const ast::LearnedBy& syntax, RuleBase& base) {
        if (!check_name(syntax.learner)) return;
        const Span where = span(syntax.learner);
        base.learned_by.learner = syntax.learner.name;
        base.learned_by.exceptions = syntax.exceptions;
        base.learned_by.line = source.line_of(where.begin) + 1;
        base.learned_by.column = source.column_of(where.begin);
        base.learned_by.span = where;
        learned_by_span_ = span(syntax);
    }

    // Lowers one statement into `base`; a statement with an error is left out.
    void add(const StatementSyntax& s, RuleBase& base) {
        const Schema& schema = *schema_;
        SchemaLowering& names = *names_;
        Statement out;
        out.kind = s.kind;
        const Span where = span(s.node());
        out.origin = {source.file().name, source.line_of(where.begin) + 1};
        const auto action = names.action_index(s.action());
        bool valid = action.has_value();
        if (s.kind == StatementKind::important && s.important.user) {
            error(*s.important.user,
                  "an 'important' statement has no 'for user' form: it says what matters for "
                  "the group; write the user's own forbid, reward or like rules instead");
            valid = false;
        } else if (s.kind != StatementKind::after && s.user()) {
            valid = user_id(*s.user(), out) && valid;
        }
        if (s.kind == StatementKind::important) {
            out.attributes = important_attributes(s.important);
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
        if (!valid) return; // a repetition is only worth reporting between valid rules
        out.action = *action;
        spans_.push_back(where);
        base.statements.push_back(std::move(out));
    }

    std::vector<CommentNode> comment_tree(const ast::Header& header, RuleBase& base) const {
        std::vector<CommentNode> top;
        top.push_back({span(header), &base.header_comments, nullptr, {}});
        if (learned_by_span_)
            top.push_back({*learned_by_span_, &base.learned_by.comments, nullptr, {}});
        for (std::size_t i = 0; i < base.statements.size(); ++i)
            top.push_back({spans_[i], &base.statements[i].comments, nullptr, {}});
        return top;
    }

    // Two statements of one kind for one action with the same condition (any two `important`
    // for one action) are neighbours in canonical order, which a rule file usually has already:
    // no map of keys, and no sort unless needed. The first in the file is kept; the others are
    // reported in file order.
    void report_repetitions(const RuleBase& base) {
        const Schema& schema = *schema_;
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
            return a.kind == b.kind && a.action == b.action && a.user == b.user &&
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
        for (const auto& [i, first] : repeated)
            error(spans_[i],
                  std::string("repeated ") + kind_name(st[i].kind) + " for action '" +
                      schema.activity().actions[st[i].action].name + "'" +
                      (st[i].user.empty() ? "" : " for user '" + st[i].user + "'") +
                      (st[i].kind == StatementKind::important ? "" : " with the same condition") +
                      " (line " + std::to_string(st[first].origin.line) + ")");
    }

private:
    // A rule's user id, within the length of a trace's user id.
    bool user_id(const ast::Identifier& id, Statement& out) {
        if (id.name.size() > max_name_bytes) {
            error(id, "user id is " + std::to_string(id.name.size()) +
                          " bytes long; the limit is " + std::to_string(max_name_bytes));
            return false;
        }
        out.user = id.name;
        return true;
    }

    std::vector<std::size_t> important_attributes(const ast::Important& s) {
        std::vector<bool> named(schema_->size(), false);
        for (const auto& a : s.attributes) {
            const auto i = names_->attribute_index(a);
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
    const Schema* schema_ = nullptr;
    std::optional<SchemaLowering> names_;
    std::vector<Span> spans_; // per lowered statement, where it is
    std::optional<Span> learned_by_span_;
};

} // namespace

std::optional<RuleBase> read_rules(const SourceFile& file, const Domain& domain,
                                   Diagnostics& diagnostics) {
    const SourceText source(file);
    if (!source.check(diagnostics)) return std::nullopt;
    const std::size_t errors_before = diagnostics.error_count();
    const DiagnosticsInOrder in_order(diagnostics);
    ParseDriver driver(source, diagnostics);
    RulesLowering lowering(source, driver.positions(), diagnostics, domain);
    const auto header = parse_header(driver);
    const auto learned_by = parse_learned_by(driver);
    // Name errors are worth reporting even when some statement did not parse; without the
    // activity, the statements are still parsed for their syntax errors.
    const auto activity = header ? lowering.activity(header->activity) : std::nullopt;
    std::optional<Schema> schema;
    if (activity) {
        schema.emplace(domain, *activity);
        lowering.use(*schema);
    }
    RuleBase base;
    if (learned_by) lowering.learned_by(*learned_by, base);
    parse_statements(driver, [&](const StatementSyntax& s) {
        if (schema) lowering.add(s, base);
    });
    if (!schema) return std::nullopt;
    base.activity = schema->activity_index();
    lowering.report_repetitions(base);
    if (lowering.failed || diagnostics.error_count() > errors_before) return std::nullopt;
    auto tree = lowering.comment_tree(*header, base);
    attach_comments(source, tree, base.end_comments);
    base.normalize(*schema);
    return base;
}

} // namespace rapport::grammar
