#include "grammar/lowering.hpp"

#include "grammar/limits.hpp"

#include "rules/suggest.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>

namespace rapport::grammar {

bool Lowering::check_name(const ast::Identifier& id) {
    if (id.name.size() <= max_name_bytes) return true;
    error(id, "name is " + std::to_string(id.name.size()) + " bytes long; the limit is " +
                  std::to_string(max_name_bytes));
    return false;
}

std::optional<double> Lowering::unit_value(const ast::Number& number, std::string_view what,
                                           double low) {
    const std::string& text = number.text;
    const char* first = text.data() + (text.starts_with('+') ? 1 : 0);
    double value = 0;
    const auto result = std::from_chars(first, text.data() + text.size(), value);
    if ((result.ec != std::errc() && result.ec != std::errc::result_out_of_range) ||
        result.ptr != text.data() + text.size()) {
        error(number, "malformed number '" + text + "'");
        return std::nullopt;
    }
    bool out_of_range = result.ec == std::errc::result_out_of_range;
    if (out_of_range && text.find_first_not_of("+-0") == text.find('.')) {
        value = 0; // an underflow such as 0.000...01: as close to zero as a double gets
        out_of_range = false;
    }
    if (out_of_range || !std::isfinite(value) || value < low || value > 1.0) {
        const std::string shown = text.size() > 24 ? text.substr(0, 20) + "..." : text;
        error(number,
              std::string(what) + " " + shown + " is outside [" + (low < 0 ? "-1" : "0") + ", 1]");
        return std::nullopt;
    }
    return value == 0.0 ? 0.0 : value; // no negative zero in the model
}

std::optional<std::size_t> SchemaLowering::action_index(const ast::Identifier& name) {
    const Activity& activity = schema_.activity();
    if (auto i = activity.action_index(name.name)) return i;
    std::vector<std::string_view> names;
    for (const auto& a : activity.actions)
        names.push_back(a.name);
    if (l_.check_name(name))
        l_.error(name, "unknown action '" + name.name + "' of activity '" + activity.name + "'" +
                           did_you_mean(name.name, names));
    return std::nullopt;
}

std::optional<std::size_t> SchemaLowering::attribute_index(const ast::Identifier& name) {
    if (auto i = schema_.find(name.name)) return i;
    if (!l_.check_name(name)) return std::nullopt;
    for (const auto& other : domain_.activities) {
        if (&other == &schema_.activity()) continue;
        for (const auto& a : other.context)
            if (a.name == name.name) {
                l_.error(name, "attribute '" + name.name +
                                   "' belongs to the context of activity '" + other.name +
                                   "', not of '" + schema_.activity().name + "'");
                return std::nullopt;
            }
    }
    std::vector<std::string_view> names;
    for (std::size_t i = 0; i < schema_.size(); ++i)
        names.push_back(schema_.attribute(i).name);
    l_.error(name, "unknown attribute '" + name.name + "'" + did_you_mean(name.name, names));
    return std::nullopt;
}

std::optional<std::size_t> SchemaLowering::value_index(const ast::Identifier& value,
                                                       const Attribute& attribute) {
    if (auto v = attribute.value_index(value.name)) return v;
    if (!l_.check_name(value)) return std::nullopt;
    std::vector<std::string_view> names(attribute.values.begin(), attribute.values.end());
    l_.error(value, "unknown value '" + value.name + "' for attribute '" + attribute.name + "'" +
                        did_you_mean(value.name, names));
    return std::nullopt;
}

std::optional<Condition> SchemaLowering::condition(const boost::optional<ast::Condition>& tests) {
    Condition c = Condition::any(schema_);
    if (!tests) return c;
    std::vector<const ast::Test*>& tested = tested_; // kept: one lowering, many conditions
    tested.assign(schema_.size(), nullptr);
    bool ok = true;
    for (const auto& t : *tests) {
        const auto i = attribute_index(t.attribute);
        if (!i) {
            ok = false;
            continue;
        }
        if (tested[*i]) {
            l_.error(t.attribute,
                     "attribute '" + t.attribute.name +
                         "' is tested twice in this condition (column " +
                         std::to_string(l_.source.column_of(l_.span(*tested[*i]).begin)) + ")");
            ok = false;
            continue;
        }
        tested[*i] = &t;
        const Attribute& attribute = schema_.attribute(*i);
        ValueMask mask = 0;
        for (const auto& v : t.rhs.values) {
            const auto value = value_index(v, attribute);
            if (!value) {
                ok = false;
                continue;
            }
            const ValueMask bit = ValueMask{1} << *value;
            if (mask & bit) {
                l_.error(v, "value '" + v.name + "' listed twice");
                ok = false;
            }
            mask |= bit;
        }
        if (t.rhs.op == ast::TestOp::not_equal) mask = full_mask(attribute.values.size()) & ~mask;
        if (mask == 0 && ok) {
            l_.error(t, "'" + t.attribute.name + " != " + t.rhs.values.front().name +
                            "' allows no value: '" + attribute.name + "' has no other value");
            ok = false;
        }
        c.set_mask(*i, mask);
    }
    return ok ? std::optional<Condition>(c) : std::nullopt;
}

std::optional<Statement> SchemaLowering::after(const ast::After& a) {
    Statement out;
    out.kind = StatementKind::after;
    const auto action = action_index(a.action);
    const auto cond = condition(a.condition);
    bool ok = action && cond;
    if (a.user) {
        l_.error(*a.user, "an 'after' statement has no 'for user' form: the context changes the "
                          "same way whoever the user is");
        ok = false;
    }
    std::vector<bool> changed(schema_.size(), false);
    for (const auto& e : a.effects) {
        const auto x = attribute_index(e.attribute);
        if (!x) {
            ok = false;
            continue;
        }
        if (schema_.is_profile(*x)) {
            l_.error(
                e.attribute,
                "attribute '" + e.attribute.name +
                    "' is a profile attribute; an action can only change the activity's context");
            ok = false;
            continue;
        }
        if (changed[*x]) {
            l_.error(e.attribute,
                     "attribute '" + e.attribute.name + "' changed twice by this statement");
            ok = false;
            continue;
        }
        changed[*x] = true;
        Effect effect{*x, {}};
        double total = 0;
        std::vector<bool> seen(schema_.cardinality(*x), false);
        for (const auto& o : e.outcomes) {
            const auto v = value_index(o.value, schema_.attribute(*x));
            if (!v) {
                ok = false;
                continue;
            }
            if (seen[*v]) {
                l_.error(o.value, "value '" + o.value.name + "' listed twice");
                ok = false;
                continue;
            }
            seen[*v] = true;
            double p = 1;
            if (o.probability) {
                const auto value = l_.unit_value(*o.probability, "probability", 0);
                if (!value) {
                    ok = false;
                    continue;
                }
                p = *value;
            } else if (e.outcomes.size() > 1) {
                l_.error(o.value, "value '" + o.value.name + "' needs a probability: '" +
                                      e.attribute.name + "' has several outcomes");
                ok = false;
                continue;
            }
            total += p;
            effect.outcomes.emplace_back(*v, p);
        }
        if (ok && std::abs(total - 1) > 1e-9) {
            // Twelve digits: a sum off by more than the tolerance never shows as "1".
            char sum[32];
            std::snprintf(sum, sizeof sum, "%.12g", total);
            l_.error(e,
                     "the probabilities of '" + e.attribute.name + "' sum to " + sum + ", not 1");
            ok = false;
        }
        std::sort(effect.outcomes.begin(), effect.outcomes.end());
        out.effects.push_back(std::move(effect));
    }
    if (!ok) return std::nullopt;
    out.action = *action;
    out.condition = *cond;
    std::sort(out.effects.begin(), out.effects.end(),
              [](const Effect& x, const Effect& y) { return x.attribute < y.attribute; });
    return out;
}

} // namespace rapport::grammar
