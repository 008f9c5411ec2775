#include "rules/trace.hpp"

#include "rules/limits.hpp"
#include "rules/suggest.hpp"

#include <iterator>
#include <optional>

namespace rapport {

namespace {

// The obsel kinds as traces name them, in ObselKind order.
constexpr const char* obsel_kind_names[] = {"env", "robot", "user"};
static_assert(std::size(obsel_kind_names) == static_cast<std::size_t>(ObselKind::user) + 1);

// What is said of a name longer than max_name_bytes.
std::string too_long(const char* what) {
    return std::string(what) + "longer than " + std::to_string(max_name_bytes) + " bytes";
}

std::string quoted(const std::string& s) {
    return "'" + (s.size() > 64 ? s.substr(0, 60) + "..." : s) + "'";
}

template <typename Range, typename Name>
std::vector<std::string_view> names_of(const Range& range, Name name) {
    std::vector<std::string_view> out;
    for (const auto& x : range)
        out.push_back(name(x));
    return out;
}

class Validator {
public:
    Validator(const Trace& t, const Domain& d)
        : trace_(t)
        , domain_(d) {}

    std::vector<TraceError> run() {
        if (trace_.id.empty()) add("trace", "empty trace id");
        if (trace_.id.size() > max_name_bytes) add("trace", too_long("trace id "));
        if (trace_.user.empty()) add("user", "empty user id");
        if (trace_.user.size() > max_name_bytes) add("user", too_long("user id "));
        const auto activity = domain_.activity_index(trace_.activity);
        if (!activity) {
            add("activity", "unknown activity " + quoted(trace_.activity) +
                                did_you_mean(trace_.activity,
                                             names_of(domain_.activities,
                                                      [](const Activity& a) -> std::string_view {
                                                          return a.name;
                                                      })));
            return errors_;
        }
        const Schema schema(domain_, *activity);
        profile(schema);
        obsels(schema);
        return errors_;
    }

private:
    void add(std::string field, std::string message) {
        errors_.push_back({std::move(field), std::move(message)});
    }

    // Checks attribute = value pairs against a set of attributes; returns false on errors.
    void pair_of(const std::string& field, const std::string& name, const std::string& value,
                 const std::vector<Attribute>& allowed, const char* what) {
        const Attribute* attribute = nullptr;
        for (const auto& a : allowed)
            if (a.name == name) attribute = &a;
        if (!attribute) {
            add(field, "unknown " + std::string(what) + " attribute " + quoted(name) +
                           did_you_mean(
                               name, names_of(allowed, [](const Attribute& a) -> std::string_view {
                                   return a.name;
                               })));
            return;
        }
        if (!attribute->value_index(value))
            add(field + "." + name,
                "unknown value " + quoted(value) + " for attribute " + quoted(name) +
                    did_you_mean(value, std::vector<std::string_view>(attribute->values.begin(),
                                                                      attribute->values.end())));
    }

    void profile(const Schema& schema) {
        std::vector<bool> seen(domain_.profile.size(), false);
        for (const auto& [name, value] : trace_.profile) {
            pair_of("profile", name, value, domain_.profile, "profile");
            for (std::size_t i = 0; i < domain_.profile.size(); ++i)
                if (domain_.profile[i].name == name) {
                    if (seen[i]) add("profile." + name, "attribute given twice");
                    seen[i] = true;
                }
        }
        for (std::size_t i = 0; i < domain_.profile.size(); ++i)
            if (!seen[i])
                add("profile", "missing profile attribute " + quoted(domain_.profile[i].name));
        (void)schema;
    }

    void obsels(const Schema& schema) {
        const Activity& activity = schema.activity();
        std::vector<bool> context_known(activity.context.size(), false);
        bool robot_before = false;
        for (std::size_t k = 0; k < trace_.obsels.size(); ++k) {
            const Obsel& o = trace_.obsels[k];
            const std::string field = "obsels[" + std::to_string(k) + "]";
            if (!o.at.empty())
                if (const std::string why = time_error(o.at); !why.empty())
                    add(field + ".at", "not an ISO 8601 time: " + quoted(o.at) + "; " + why);
            if (o.subject.size() > max_name_bytes) add(field + ".subject", too_long(""));
            switch (o.kind) {
            case ObselKind::env:
                for (const auto& [name, value] : o.attrs) {
                    pair_of(field + ".attrs", name, value, activity.context, "context");
                    for (std::size_t i = 0; i < activity.context.size(); ++i)
                        if (activity.context[i].name == name) context_known[i] = true;
                }
                break;
            case ObselKind::robot:
                robot_before = true;
                if (!activity.action_index(o.action))
                    add(field + ".action",
                        "unknown action " + quoted(o.action) + " of activity " +
                            quoted(activity.name) +
                            did_you_mean(
                                o.action,
                                names_of(activity.actions, [](const Action& a) -> std::string_view {
                                    return a.name;
                                })));
                break;
            case ObselKind::user:
                if (!domain_.feedback_index(o.feedback))
                    add(field + ".feedback",
                        "unknown feedback " + quoted(o.feedback) +
                            did_you_mean(o.feedback,
                                         names_of(domain_.feedback,
                                                  [](const FeedbackValue& f) -> std::string_view {
                                                      return f.name;
                                                  })));
                if (!robot_before) {
                    add(field, "feedback with no robot action before it");
                } else if (k > 0 && trace_.obsels[k - 1].kind == ObselKind::robot) {
                    std::string unknown;
                    std::size_t count = 0;
                    for (std::size_t i = 0; i < context_known.size(); ++i)
                        if (!context_known[i])
                            unknown += (count++ ? ", " : "") + quoted(activity.context[i].name);
                    if (count > 0)
                        add(field, "feedback on " + quoted(trace_.obsels[k - 1].action) +
                                       " while context " +
                                       (count == 1 ? "attribute " : "attributes ") + unknown +
                                       (count == 1 ? " is" : " are") +
                                       " unknown: no env obsel set " +
                                       (count == 1 ? "it" : "them") + " before");
                }
                break;
            }
        }
    }

    // What is wrong with a time (`at`), or "" when it is one. The accepted forms are those of
    // RFC 3339 and ISO 8601: YYYY-MM-DD, optionally followed by T (or a space) and
    // hh:mm[:ss[.fraction]], then optionally Z or a zone +hh:mm / -hh:mm; every field in its
    // range (a month's days, 29 February in leap years only, seconds up to 60 for a leap second).
    static std::string time_error(const std::string& s) {
        const char* const form = "expected YYYY-MM-DD[THH:MM[:SS[.fraction]]][Z|+HH:MM|-HH:MM]";
        auto digits = [&](std::size_t at, std::size_t n) {
            if (at + n > s.size()) return false;
            for (std::size_t i = at; i < at + n; ++i)
                if (s[i] < '0' || s[i] > '9') return false;
            return true;
        };
        auto number = [&](std::size_t at, std::size_t n) {
            int v = 0;
            for (std::size_t i = at; i < at + n; ++i)
                v = v * 10 + (s[i] - '0');
            return v;
        };
        auto outside = [](const char* what, int v, int low, int high) {
            return std::string(what) + " " + std::to_string(v) + " is not in " +
                   std::to_string(low) + ".." + std::to_string(high);
        };
        if (!digits(0, 4) || s.size() < 10 || s[4] != '-' || !digits(5, 2) || s[7] != '-' ||
            !digits(8, 2))
            return form;
        const int year = number(0, 4), month = number(5, 2), day = number(8, 2);
        if (month < 1 || month > 12) return outside("month", month, 1, 12);
        static constexpr int days[] = {31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
        const bool leap = (year % 4 == 0 && year % 100 != 0) || year % 400 == 0;
        const int last = days[month - 1] + (month == 2 && leap ? 1 : 0);
        if (day < 1 || day > last)
            return outside("day", day, 1, last) + " (month " + std::to_string(month) + " of " +
                   std::to_string(year) + ")";
        if (s.size() == 10) return "";
        if ((s[10] != 'T' && s[10] != ' ') || !digits(11, 2) || s.size() < 16 || s[13] != ':' ||
            !digits(14, 2))
            return form;
        if (number(11, 2) > 23) return outside("hour", number(11, 2), 0, 23);
        if (number(14, 2) > 59) return outside("minute", number(14, 2), 0, 59);
        std::size_t i = 16;
        if (i < s.size() && s[i] == ':') {
            if (!digits(i + 1, 2)) return form;
            if (number(i + 1, 2) > 60) return outside("second", number(i + 1, 2), 0, 60);
            i += 3;
            if (i < s.size() && s[i] == '.') {
                ++i;
                const std::size_t start = i;
                while (i < s.size() && s[i] >= '0' && s[i] <= '9')
                    ++i;
                if (i == start) return form;
            }
        }
        if (i == s.size()) return "";
        if (s[i] == 'Z') return i + 1 == s.size() ? "" : form;
        if (s[i] == '+' || s[i] == '-') {
            if (s.size() != i + 6 || !digits(i + 1, 2) || s[i + 3] != ':' || !digits(i + 4, 2))
                return form;
            if (number(i + 1, 2) > 23) return outside("zone hour", number(i + 1, 2), 0, 23);
            if (number(i + 4, 2) > 59) return outside("zone minute", number(i + 4, 2), 0, 59);
            return "";
        }
        return form;
    }

    const Trace& trace_;
    const Domain& domain_;
    std::vector<TraceError> errors_;
};

} // namespace

const char* obsel_kind_name(ObselKind kind) {
    return obsel_kind_names[static_cast<std::size_t>(kind)];
}

std::optional<ObselKind> obsel_kind_named(std::string_view name) {
    for (std::size_t k = 0; k < std::size(obsel_kind_names); ++k)
        if (name == obsel_kind_names[k]) return static_cast<ObselKind>(k);
    return std::nullopt;
}

std::string obsel_kind_list() {
    const std::size_t n = std::size(obsel_kind_names);
    std::string out;
    for (std::size_t k = 0; k < n; ++k) {
        if (k > 0) out += k + 1 == n ? " or " : ", ";
        out += obsel_kind_names[k];
    }
    return out;
}

std::vector<TraceError> validate_trace(const Trace& trace, const Domain& domain) {
    return Validator(trace, domain).run();
}

std::vector<FeedbackReward> extract_feedback_rewards(const Trace& trace, const Domain& domain) {
    std::vector<FeedbackReward> out;
    const auto activity = domain.activity_index(trace.activity);
    if (!activity) return out;
    const Schema schema(domain, *activity);
    Situation situation(schema.size(), 0);
    for (const auto& [name, value] : trace.profile)
        if (const auto i = schema.find(name))
            situation[*i] = static_cast<std::uint8_t>(*schema.attribute(*i).value_index(value));
    const Activity& act = schema.activity();
    for (std::size_t k = 0; k < trace.obsels.size(); ++k) {
        const Obsel& o = trace.obsels[k];
        if (o.kind == ObselKind::env) {
            for (const auto& [name, value] : o.attrs)
                if (const auto i = schema.find(name); i && !schema.is_profile(*i))
                    situation[*i] =
                        static_cast<std::uint8_t>(*schema.attribute(*i).value_index(value));
        } else if (o.kind == ObselKind::user && k > 0 &&
                   trace.obsels[k - 1].kind == ObselKind::robot) {
            const std::size_t feedback = *domain.feedback_index(o.feedback);
            FeedbackReward r;
            r.activity = *activity;
            r.situation = situation;
            r.action = *act.action_index(trace.obsels[k - 1].action);
            r.feedback = feedback;
            r.value = domain.feedback[feedback].value;
            r.trace = trace.id;
            r.obsel = k;
            out.push_back(std::move(r));
        }
    }
    return out;
}

} // namespace rapport
