// Domain files: parsing block by block, then lowering into rules::Domain with the checks of
// docs/formats.md#domain-files (unique names in their scope, non-empty domains, feedback values in
// [-1, 1]).
#include "grammar/attach_comments.hpp"
#include "grammar/domain_grammar.hpp"
#include "grammar/lowering.hpp"
#include "grammar/parse_driver.hpp"
#include "grammar/reader.hpp"
#include "rules/rule_base.hpp"
#include "rules/suggest.hpp"

#include <algorithm>

#include <map>

namespace rapport::grammar {

namespace {

// The feedback block's entry that is the silence value, not a feedback value.
constexpr std::string_view silence_name = "silence";

struct DomainSyntax {
    std::vector<ast::AttributeBlock> profiles;
    std::vector<ast::FeedbackBlock> feedbacks;
    std::vector<ast::Activity> activities;
};

DomainSyntax parse_domain_syntax(ParseDriver& driver) {
    DomainSyntax syntax;
    while (!driver.at_end() && !driver.diagnostics().full()) {
        const std::string_view word = driver.next_word();
        bool ok = false;
        if (word == "profile") {
            ok = driver.parse(profile_block(), syntax.profiles.emplace_back());
        } else if (word == "feedback") {
            ok = driver.parse(feedback_block(), syntax.feedbacks.emplace_back());
        } else if (word == "activity") {
            ok = driver.parse(activity_block(), syntax.activities.emplace_back());
        } else {
            driver.expected(driver.offset(), "'profile', 'feedback' or 'activity'");
        }
        if (!ok) driver.recover({"profile", "feedback", "activity"});
    }
    return syntax;
}

class DomainLowering : public Lowering {
public:
    using Lowering::Lowering;

    Attribute attribute(const ast::Attribute& a) {
        Attribute out;
        out.name = a.name.name;
        check_name(a.name);
        std::map<std::string, const ast::Identifier*> seen;
        for (const auto& v : a.values) {
            if (!check_name(v)) continue;
            if (!seen.emplace(v.name, &v).second) {
                error(v, "value '" + v.name + "' repeated in attribute '" + a.name.name + "'");
                continue;
            }
            out.values.push_back(v.name);
        }
        if (out.values.size() > max_values_per_attribute)
            error(a.name, "attribute '" + a.name.name + "' has " +
                              std::to_string(out.values.size()) + " values; the limit is " +
                              std::to_string(max_values_per_attribute));
        return out;
    }

    // Attribute names are unique across the profile and each activity's context; duplicates
    // are reported from `first_new` on, so that the profile's are reported once.
    void unique_attributes(const std::vector<const ast::Attribute*>& attributes,
                           std::size_t first_new = 0) {
        std::map<std::string, const ast::Attribute*> seen;
        for (std::size_t i = 0; i < attributes.size(); ++i) {
            const auto* a = attributes[i];
            if (!seen.emplace(a->name.name, a).second && i >= first_new)
                error(a->name, "attribute '" + a->name.name + "' declared twice (line " +
                                   line_of(*seen[a->name.name]) + ")");
        }
    }

    std::string line_of(const x3::position_tagged& node) const {
        return std::to_string(source.line_of(span(node).begin) + 1);
    }

    Domain lower(const DomainSyntax& syntax) {
        Domain domain;
        for (std::size_t i = 1; i < syntax.profiles.size(); ++i)
            error(syntax.profiles[i],
                  "a second profile block; the first is at line " + line_of(syntax.profiles[0]));
        for (std::size_t i = 1; i < syntax.feedbacks.size(); ++i)
            error(syntax.feedbacks[i],
                  "a second feedback block; the first is at line " + line_of(syntax.feedbacks[0]));
        std::vector<const ast::Attribute*> profile_syntax;
        if (!syntax.profiles.empty()) {
            domain.has_profile_block = true;
            for (const auto& a : syntax.profiles[0].attributes) {
                domain.profile.push_back(attribute(a));
                profile_syntax.push_back(&a);
            }
        }
        unique_attributes(profile_syntax);
        if (!syntax.feedbacks.empty()) {
            std::map<std::string, const ast::FeedbackEntry*> seen;
            for (const auto& e : syntax.feedbacks[0].entries) {
                check_name(e.name);
                if (!seen.emplace(e.name.name, &e).second) {
                    error(e.name, (e.name.name == silence_name ? std::string("the silence value")
                                                               : "feedback '" + e.name.name + "'") +
                                      " declared twice (line " + line_of(*seen[e.name.name]) + ")");
                    continue;
                }
                // `silence` is a reserved name there: the value of no answer, not a feedback
                // value (docs/formats.md#domain-files).
                if (e.name.name == silence_name) {
                    domain.silence = unit_value(e.value, "silence value").value_or(0);
                    continue;
                }
                const auto value = unit_value(e.value, "feedback value");
                domain.feedback.push_back({e.name.name, value.value_or(0), {}});
            }
        }
        if (domain.feedback.empty())
            file_error(syntax.feedbacks.empty()
                           ? "the domain declares no feedback block; learning needs feedback values"
                       : domain.silence ? "the feedback block declares no feedback value "
                                          "besides silence; answers need at least one"
                                        : "the feedback block declares no value");
        std::map<std::string, const ast::Activity*> activities;
        for (const auto& a : syntax.activities) {
            check_name(a.name);
            if (!activities.emplace(a.name.name, &a).second) {
                error(a.name, "activity '" + a.name.name + "' declared twice (line " +
                                  line_of(*activities[a.name.name]) + ")");
                continue;
            }
            domain.activities.push_back(activity(a, profile_syntax));
        }
        if (syntax.activities.empty()) file_error("the domain declares no activity");
        // Dynamics name the activity's actions and context: lowered once all are declared.
        if (!failed)
            for (std::size_t a = 0; a < syntax.activities.size(); ++a) {
                const Schema schema(domain, a);
                std::map<std::pair<std::size_t, std::vector<ValueMask>>, std::uint32_t> seen;
                for (const auto& after : syntax.activities[a].dynamics) {
                    auto statement = SchemaLowering(*this, domain, schema).after(after);
                    if (!statement) continue;
                    statement->origin = {source.file().name, source.line_of(span(after).begin) + 1};
                    std::vector<ValueMask> key;
                    for (std::size_t i = 0; i < schema.size(); ++i)
                        key.push_back(statement->condition.mask(i));
                    if (const auto [it, fresh] = seen.emplace(
                            std::make_pair(statement->action, key), statement->origin.line);
                        !fresh)
                        error(after, "repeated after for action '" + after.action.name +
                                         "' with the same condition (line " +
                                         std::to_string(it->second) + ")");
                    domain.activities[a].dynamics.push_back(std::move(*statement));
                }
            }
        return domain;
    }

    Activity activity(const ast::Activity& a, std::vector<const ast::Attribute*> attributes) {
        Activity out;
        out.name = a.name.name;
        const std::size_t profile_count = attributes.size();
        if (a.context) {
            out.has_context_block = true;
            for (const auto& c : a.context->attributes) {
                out.context.push_back(attribute(c));
                attributes.push_back(&c);
            }
        }
        unique_attributes(attributes, profile_count);
        if (a.phases.empty()) error(a.name, "activity '" + a.name.name + "' has no phase");
        std::map<std::string, const ast::Phase*> phases;
        std::map<std::string, const ast::Identifier*> actions;
        for (const auto& p : a.phases) {
            if (out.phases.size() == max_phases_per_activity) {
                error(p.name, "activity '" + a.name.name + "' has more than " +
                                  std::to_string(max_phases_per_activity) +
                                  " phases; the limit is " +
                                  std::to_string(max_phases_per_activity));
                break;
            }
            check_name(p.name);
            if (!phases.emplace(p.name.name, &p).second) {
                error(p.name, "phase '" + p.name.name + "' declared twice (line " +
                                  line_of(*phases[p.name.name]) + ")");
                continue;
            }
            Phase phase;
            phase.name = p.name.name;
            for (const auto& action : p.actions) {
                if (!check_name(action)) continue;
                if (!actions.emplace(action.name, &action).second) {
                    error(action, "action '" + action.name + "' declared twice in activity '" +
                                      a.name.name + "' (line " + line_of(*actions[action.name]) +
                                      ")");
                    continue;
                }
                phase.actions.push_back(out.actions.size());
                out.actions.push_back({action.name, out.phases.size()});
            }
            out.phases.push_back(std::move(phase));
        }
        return out;
    }

    void file_error(std::string message) {
        const std::uint32_t at = source.start();
        diagnostics.error(source.file(), {at, at}, std::move(message));
        failed = true;
    }

    // Builds the tree that comment attachment walks, over the lowered model.
    std::vector<CommentNode> comment_tree(const DomainSyntax& syntax, Domain& domain) const {
        std::vector<CommentNode> top;
        auto attributes = [&](const std::vector<ast::Attribute>& from, std::vector<Attribute>& to) {
            std::vector<CommentNode> nodes;
            for (std::size_t i = 0; i < from.size(); ++i)
                nodes.push_back({span(from[i]), &to[i].comments, nullptr, {}});
            return nodes;
        };
        if (!syntax.profiles.empty())
            top.push_back({span(syntax.profiles[0]), nullptr, &domain.profile_comments,
                           attributes(syntax.profiles[0].attributes, domain.profile)});
        if (!syntax.feedbacks.empty()) {
            CommentNode block{span(syntax.feedbacks[0]), nullptr, &domain.feedback_comments, {}};
            const auto& entries = syntax.feedbacks[0].entries;
            for (std::size_t i = 0, f = 0; i < entries.size(); ++i)
                block.children.push_back({span(entries[i]),
                                          entries[i].name.name == silence_name
                                              ? &domain.silence_comments
                                              : &domain.feedback[f++].comments,
                                          nullptr,
                                          {}});
            top.push_back(std::move(block));
        }
        for (std::size_t i = 0; i < syntax.activities.size(); ++i) {
            const auto& a = syntax.activities[i];
            Activity& activity = domain.activities[i];
            CommentNode block{span(a), nullptr, &activity.comments, {}};
            if (a.context)
                block.children.push_back({span(*a.context), nullptr, &activity.context_comments,
                                          attributes(a.context->attributes, activity.context)});
            for (std::size_t p = 0; p < a.phases.size(); ++p)
                block.children.push_back(
                    {span(a.phases[p]), &activity.phases[p].comments, nullptr, {}});
            for (std::size_t k = 0; k < a.dynamics.size(); ++k)
                block.children.push_back(
                    {span(a.dynamics[k]), &activity.dynamics[k].comments, nullptr, {}});
            top.push_back(std::move(block));
        }
        // Blocks may be written in any order; attachment walks them in file order.
        std::sort(top.begin(), top.end(), [](const CommentNode& x, const CommentNode& y) {
            return x.span.begin < y.span.begin;
        });
        return top;
    }
};

} // namespace

std::optional<Domain> read_domain(const SourceFile& file, Diagnostics& diagnostics) {
    const SourceText source(file);
    if (!source.check(diagnostics)) return std::nullopt;
    const std::size_t errors_before = diagnostics.error_count();
    const DiagnosticsInOrder in_order(diagnostics);
    ParseDriver driver(source, diagnostics);
    const DomainSyntax syntax = parse_domain_syntax(driver);
    if (diagnostics.error_count() > errors_before) return std::nullopt;
    DomainLowering lowering(source, driver.positions(), diagnostics);
    Domain domain = lowering.lower(syntax);
    if (lowering.failed) return std::nullopt;
    auto tree = lowering.comment_tree(syntax, domain);
    attach_comments(source, tree, domain.end_comments);
    for (std::size_t a = 0; a < domain.activities.size(); ++a) {
        const Schema schema(domain, a);
        auto& dynamics = domain.activities[a].dynamics;
        std::stable_sort(
            dynamics.begin(), dynamics.end(),
            [&](const Statement& x, const Statement& y) { return canonical_less(schema, x, y); });
    }
    return domain;
}

} // namespace rapport::grammar
