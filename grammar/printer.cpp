#include "grammar/printer.hpp"

#include <algorithm>
#include <bit>
#include <charconv>

namespace rapport::grammar {

namespace {

constexpr std::size_t line_limit = 100;

void put_before(std::string& out, const std::vector<std::string>& comments, std::size_t indent) {
    for (const auto& c : comments)
        out.append(indent, ' ').append(c).append("\n");
}

// Ends a line of code, with its trailing comment at the column it was written at when that
// leaves two spaces and stays within the line limit (so hand alignment survives), else two
// spaces after the code.
void end_line(std::string& out, std::size_t line_begin, const Comments& comments) {
    if (!comments.after.empty()) {
        const std::size_t length = out.size() - line_begin;
        const std::size_t wanted = comments.after_column > 0 ? comments.after_column - 1 : 0;
        const bool keep = wanted >= length + 2 && wanted + comments.after.size() <= line_limit;
        out.append(keep ? wanted - length : 2, ' ').append(comments.after);
    }
    out += '\n';
}

// `head` followed by `names` separated by " | ", wrapped before a " | " past the line limit
// with the continuation's bar two columns left of the first value.
void put_alternatives(std::string& out, const std::string& head,
                      const std::vector<std::string>& names, const Comments& comments) {
    std::size_t line_begin = out.size();
    out += head;
    const std::size_t value_column = head.size();
    for (std::size_t i = 0; i < names.size(); ++i) {
        if (i > 0) {
            if (out.size() - line_begin + 3 + names[i].size() > line_limit) {
                out += '\n';
                line_begin = out.size();
                out.append(value_column >= 2 ? value_column - 2 : 0, ' ');
                out += "| ";
            } else {
                out += " | ";
            }
        }
        out += names[i];
    }
    end_line(out, line_begin, comments);
}

std::size_t longest_name(const std::vector<Attribute>& attributes) {
    std::size_t n = 0;
    for (const auto& a : attributes)
        n = std::max(n, a.name.size());
    return n;
}

void put_attributes(std::string& out, const std::vector<Attribute>& attributes,
                    std::size_t indent) {
    const std::size_t width = longest_name(attributes) + 2;
    for (const auto& a : attributes) {
        put_before(out, a.comments.before, indent);
        std::string head(indent, ' ');
        head += a.name + ":";
        head.append(indent + width - head.size(), ' ');
        put_alternatives(out, head, a.values, a.comments);
    }
}

void open_block(std::string& out, const std::string& opener, const BlockComments& c,
                std::size_t indent) {
    put_before(out, c.head.before, indent);
    const std::size_t begin = out.size();
    out.append(indent, ' ').append(opener).append(" {");
    end_line(out, begin, c.head);
}

void close_block(std::string& out, const BlockComments& c, std::size_t indent) {
    put_before(out, c.tail, indent + 4);
    const std::size_t begin = out.size();
    out.append(indent, ' ').append("}");
    end_line(out, begin, c.close);
}

void put_test(std::string& out, const Attribute& attribute, ValueMask mask) {
    const std::size_t n = attribute.values.size();
    const int count = std::popcount(mask);
    out += attribute.name;
    if (count == 1) {
        out.append(" = ").append(attribute.values[std::countr_zero(mask)]);
        return;
    }
    if (n >= 3 && static_cast<std::size_t>(count) == n - 1) {
        out.append(" != ").append(attribute.values[std::countr_zero(full_mask(n) & ~mask)]);
        return;
    }
    out += " in {";
    bool first = true;
    for (std::size_t v = 0; v < n; ++v) {
        if (!((mask >> v) & 1U)) continue;
        if (!first) out += ", ";
        out += attribute.values[v];
        first = false;
    }
    out += '}';
}

// The tests of a condition, appended to `out`; false if it has none (`*`).
bool put_condition(std::string& out, const Condition& condition, const Schema& schema,
                   const char* before) {
    bool any = false;
    for (std::size_t i = 0; i < schema.size(); ++i) {
        if (condition.is_any(schema, i)) continue;
        out += any ? " and " : before;
        put_test(out, schema.attribute(i), condition.mask(i));
        any = true;
    }
    return any;
}

void put_number(std::string& out, double value) {
    if (value == 0) {
        out += "+0";
        return;
    }
    char buffer[1100];
    const auto r = std::to_chars(buffer, buffer + sizeof buffer, value, std::chars_format::fixed);
    if (value > 0) out += '+';
    out.append(buffer, r.ptr);
}

void put_user(std::string& out, const std::string& user) {
    if (!user.empty()) out.append(" for user ").append(user);
}

// A statement, appended to `out`: printing a large rule file builds no string per statement.
void put_statement(std::string& out, const Statement& statement, const Schema& schema) {
    const std::string& action = schema.activity().actions[statement.action].name;
    switch (statement.kind) {
    case StatementKind::important:
        out.append("important ").append(action).append(":");
        for (std::size_t i = 0; i < statement.attributes.size(); ++i)
            out.append(i == 0 ? " " : ", ").append(schema.attribute(statement.attributes[i]).name);
        break;
    case StatementKind::forbid:
        out.append("forbid ").append(action);
        put_user(out, statement.user);
        put_condition(out, statement.condition, schema, " when ");
        break;
    case StatementKind::reward:
        out.append("reward ").append(action);
        put_user(out, statement.user);
        put_condition(out, statement.condition, schema, " when ");
        out += " => ";
        put_number(out, statement.value);
        break;
    case StatementKind::like:
        out.append("like ").append(action);
        put_user(out, statement.user);
        put_condition(out, statement.condition, schema, " when ");
        break;
    case StatementKind::after:
        out.append("after ").append(action);
        put_condition(out, statement.condition, schema, " when ");
        out += ":";
        for (std::size_t k = 0; k < statement.effects.size(); ++k) {
            const Effect& e = statement.effects[k];
            const Attribute& attribute = schema.attribute(e.attribute);
            out.append(k ? ", " : " ").append(attribute.name).append(" =");
            const bool certain = e.outcomes.size() == 1 && e.outcomes[0].second == 1;
            for (std::size_t o = 0; o < e.outcomes.size(); ++o) {
                out.append(o ? " | " : " ").append(attribute.values[e.outcomes[o].first]);
                if (!certain) out.append(" ").append(format_probability(e.outcomes[o].second));
            }
        }
        break;
    }
}

} // namespace

std::string format_probability(double p) {
    const std::string s = format_number(p);
    return s[0] == '+' ? s.substr(1) : s; // a probability is never negative: no sign
}

std::string format_number(double value) {
    std::string s;
    put_number(s, value);
    return s;
}

std::string print_condition(const Condition& condition, const Schema& schema) {
    std::string s;
    put_condition(s, condition, schema, "");
    return s;
}

std::string print_statement(const Statement& statement, const Schema& schema) {
    std::string s;
    put_statement(s, statement, schema);
    return s;
}

std::string print_rules(const RuleBase& rules, const Domain& domain,
                        std::vector<std::uint32_t>* lines) {
    const Schema schema(domain, rules.activity);
    std::vector<const Statement*> ordered;
    for (const auto& s : rules.statements)
        ordered.push_back(&s);
    auto less = [&](const Statement* a, const Statement* b) {
        return canonical_less(schema, *a, *b);
    };
    if (!std::is_sorted(ordered.begin(), ordered.end(), less)) // as a normalized base is
        std::stable_sort(ordered.begin(), ordered.end(), less);
    std::string out;
    put_before(out, rules.header_comments.before, 0);
    std::size_t begin = out.size();
    out += "rules for " + schema.activity().name;
    end_line(out, begin, rules.header_comments);
    if (const LearnedBy& by = rules.learned_by; !by.learner.empty()) {
        put_before(out, by.comments.before, 0);
        begin = out.size();
        out += "learned by " + by.learner + (by.exceptions ? " with exceptions" : "");
        end_line(out, begin, by.comments);
    }
    if (lines) lines->assign(rules.statements.size(), 0);
    std::uint32_t line = 1;
    std::size_t counted = 0; // out[0, counted) holds line - 1 line breaks
    const Statement* previous = nullptr;
    for (const Statement* s : ordered) {
        if (!previous || previous->kind != s->kind || previous->user != s->user) out += '\n';
        put_before(out, s->comments.before, 0);
        begin = out.size();
        if (lines) {
            line += static_cast<std::uint32_t>(
                std::count(out.begin() + static_cast<std::ptrdiff_t>(counted), out.end(), '\n'));
            counted = out.size();
            (*lines)[static_cast<std::size_t>(s - rules.statements.data())] = line;
        }
        put_statement(out, *s, schema);
        end_line(out, begin, s->comments);
        previous = s;
    }
    if (!rules.end_comments.empty()) {
        out += '\n';
        put_before(out, rules.end_comments, 0);
    }
    return out;
}

std::string print_domain(const Domain& domain) {
    std::string out;
    auto separate = [&] {
        if (!out.empty()) out += '\n';
    };
    if (domain.has_profile_block) {
        open_block(out, "profile", domain.profile_comments, 0);
        put_attributes(out, domain.profile, 4);
        close_block(out, domain.profile_comments, 0);
    }
    if (!domain.feedback.empty()) {
        separate();
        open_block(out, "feedback", domain.feedback_comments, 0);
        std::size_t width = 0;
        for (const auto& f : domain.feedback)
            width = std::max(width, f.name.size());
        if (domain.silence) width = std::max(width, std::size_t{7}); // "silence"
        for (const auto& f : domain.feedback) {
            put_before(out, f.comments.before, 4);
            const std::size_t begin = out.size();
            out += "    " + f.name;
            out.append(width - f.name.size(), ' ');
            out += " = " + format_number(f.value);
            end_line(out, begin, f.comments);
        }
        // The silence value last, aligned with the feedback values.
        if (domain.silence) {
            put_before(out, domain.silence_comments.before, 4);
            const std::size_t begin = out.size();
            out += "    silence";
            out.append(width - std::min(width, std::size_t{7}), ' ');
            out += " = " + format_number(*domain.silence);
            end_line(out, begin, domain.silence_comments);
        }
        close_block(out, domain.feedback_comments, 0);
    }
    for (const auto& activity : domain.activities) {
        separate();
        open_block(out, "activity " + activity.name, activity.comments, 0);
        if (activity.has_context_block) {
            open_block(out, "context", activity.context_comments, 4);
            put_attributes(out, activity.context, 8);
            close_block(out, activity.context_comments, 4);
        }
        std::size_t width = 0;
        for (const auto& p : activity.phases)
            width = std::max(width, p.name.size());
        for (const auto& p : activity.phases) {
            put_before(out, p.comments.before, 4);
            std::string head = "    phase " + p.name + ":";
            head.append(10 + width + 2 - head.size(), ' ');
            std::vector<std::string> names;
            for (const std::size_t a : p.actions)
                names.push_back(activity.actions[a].name);
            put_alternatives(out, head, names, p.comments);
        }
        const Schema schema(domain, static_cast<std::size_t>(&activity - domain.activities.data()));
        for (const auto& d : activity.dynamics) {
            put_before(out, d.comments.before, 4);
            const std::size_t begin = out.size();
            out += "    " + print_statement(d, schema);
            end_line(out, begin, d.comments);
        }
        close_block(out, activity.comments, 0);
    }
    if (!domain.end_comments.empty()) {
        separate();
        put_before(out, domain.end_comments, 0);
    }
    return out;
}

} // namespace rapport::grammar
