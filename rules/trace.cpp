#include "rules/trace.hpp"

#include "rules/limits.hpp"
#include "rules/suggest.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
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

// What is wrong with a time (`at`), or "" when it is one. The accepted forms are those of
// RFC 3339 and ISO 8601: YYYY-MM-DD, optionally followed by T (or a space) and
// hh:mm[:ss[.fraction]], then optionally Z or a zone +hh:mm / -hh:mm; every field in its
// range (a month's days, 29 February in leap years only, seconds up to 60 for a leap second).
std::string time_error(const std::string& s) {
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
        return std::string(what) + " " + std::to_string(v) + " is not in " + std::to_string(low) +
               ".." + std::to_string(high);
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

// A time (`at`) as seconds since 1970-01-01T00:00:00Z, or nothing when it is empty or not a
// time. A time without a zone is taken as UTC: only differences between a trace's times matter.
std::optional<double> seconds_of(const std::string& s) {
    if (s.empty() || !time_error(s).empty()) return std::nullopt;
    auto number = [&](std::size_t at, std::size_t n) {
        int v = 0;
        for (std::size_t i = at; i < at + n; ++i)
            v = v * 10 + (s[i] - '0');
        return v;
    };
    // Days since 1970-01-01 of a civil date (H. Hinnant's days_from_civil).
    const int month = number(5, 2), day = number(8, 2);
    const int y = number(0, 4) - (month <= 2 ? 1 : 0);
    const int era = y / 400, yoe = y - era * 400;
    const int doy = (153 * (month + (month > 2 ? -3 : 9)) + 2) / 5 + day - 1;
    const long days = era * 146097L + yoe * 365L + yoe / 4 - yoe / 100 + doy - 719468L;
    double out = static_cast<double>(days) * 86400;
    if (s.size() == 10) return out;
    out += number(11, 2) * 3600.0 + number(14, 2) * 60.0;
    std::size_t i = 16;
    if (i < s.size() && s[i] == ':') {
        out += number(i + 1, 2);
        i += 3;
        if (i < s.size() && s[i] == '.') {
            double scale = 0.1;
            for (++i; i < s.size() && s[i] >= '0' && s[i] <= '9'; ++i, scale /= 10)
                out += (s[i] - '0') * scale;
        }
    }
    if (i < s.size() && (s[i] == '+' || s[i] == '-')) {
        const double zone = number(i + 1, 2) * 3600.0 + number(i + 4, 2) * 60.0;
        out += s[i] == '+' ? -zone : zone;
    }
    return out;
}

// Which robot obsel each user obsel counts for (docs/formats.md#feedback-rewards), before any
// answer window: the one it `answers`, else the last robot action before it not yet answered;
// an action is answered once. Tolerates an invalid trace (an `answers` that names no earlier
// robot obsel counts for nothing), so that validation can use it too.
struct Answers {
    std::vector<std::optional<std::size_t>> counts_for;  // by obsel; user obsels only
    std::vector<std::optional<std::size_t>> answered_by; // by obsel; robot obsels only
};

Answers assign_answers(const Trace& trace) {
    const std::size_t n = trace.obsels.size();
    Answers out{std::vector<std::optional<std::size_t>>(n),
                std::vector<std::optional<std::size_t>>(n)};
    std::vector<std::size_t> open; // robot obsels not yet answered, in obsel order
    for (std::size_t k = 0; k < n; ++k) {
        const Obsel& o = trace.obsels[k];
        if (o.kind == ObselKind::robot) {
            open.push_back(k);
        } else if (o.kind == ObselKind::user) {
            std::optional<std::size_t> target;
            if (o.answers) {
                const std::size_t j = *o.answers;
                if (j < k && trace.obsels[j].kind == ObselKind::robot && !out.answered_by[j])
                    target = j;
            } else if (!open.empty()) {
                target = open.back();
            }
            if (!target) continue;
            out.counts_for[k] = target;
            out.answered_by[*target] = k;
            open.erase(std::find(open.begin(), open.end(), *target));
        }
    }
    return out;
}

// The number of seconds as a message says it: 12, 2.5.
std::string seconds_text(double s) {
    char buffer[32];
    std::snprintf(buffer, sizeof buffer, "%g", s);
    return buffer;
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
        profile();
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

    // Each profile attribute at most once; one left out, or given as null, is unknown.
    void profile() {
        std::vector<bool> seen(domain_.profile.size(), false);
        auto once = [&](const std::string& name) {
            for (std::size_t i = 0; i < domain_.profile.size(); ++i)
                if (domain_.profile[i].name == name) {
                    if (seen[i]) add("profile." + name, "attribute given twice");
                    seen[i] = true;
                }
        };
        for (const auto& [name, value] : trace_.profile) {
            pair_of("profile", name, value, domain_.profile, "profile");
            once(name);
        }
        for (const auto& name : trace_.null_profile) {
            if (std::none_of(domain_.profile.begin(), domain_.profile.end(),
                             [&](const Attribute& a) { return a.name == name; }))
                add("profile",
                    "unknown profile attribute " + quoted(name) +
                        did_you_mean(name, names_of(domain_.profile,
                                                    [](const Attribute& a) -> std::string_view {
                                                        return a.name;
                                                    })));
            once(name);
        }
    }

    void obsels(const Schema& schema) {
        const Activity& activity = schema.activity();
        std::vector<bool> context_known(activity.context.size(), false);
        // At each robot obsel, the context attributes no env obsel had set yet ("" when none).
        std::vector<std::string> unknown_at(trace_.obsels.size());
        const Answers answers = assign_answers(trace_);
        bool robot_before = false;
        for (std::size_t k = 0; k < trace_.obsels.size(); ++k) {
            const Obsel& o = trace_.obsels[k];
            const std::string field = "obsels[" + std::to_string(k) + "]";
            if (!o.at.empty())
                if (const std::string why = time_error(o.at); !why.empty())
                    add(field + ".at", "not an ISO 8601 time: " + quoted(o.at) + "; " + why);
            if (o.subject.size() > max_name_bytes) add(field + ".subject", too_long(""));
            if (o.probability && o.kind != ObselKind::robot)
                add(field + ".probability", "only a robot obsel has a probability");
            if (o.answers && o.kind != ObselKind::user)
                add(field + ".answers", "only a user obsel answers");
            switch (o.kind) {
            case ObselKind::env:
                for (const auto& [name, value] : o.attrs) {
                    pair_of(field + ".attrs", name, value, activity.context, "context");
                    for (std::size_t i = 0; i < activity.context.size(); ++i)
                        if (activity.context[i].name == name) context_known[i] = true;
                }
                break;
            case ObselKind::robot: {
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
                if (o.probability && !(*o.probability >= 0 && *o.probability <= 1))
                    add(field + ".probability",
                        "expected a number from 0 to 1, found " + seconds_text(*o.probability));
                std::size_t count = 0;
                for (std::size_t i = 0; i < context_known.size(); ++i)
                    if (!context_known[i])
                        unknown_at[k] += (count++ ? ", " : "") + quoted(activity.context[i].name);
                if (count > 0)
                    unknown_at[k] = (count == 1 ? "attribute " : "attributes ") + unknown_at[k] +
                                    (count == 1 ? " is" : " are") + " unknown: no env obsel set " +
                                    (count == 1 ? "it" : "them") + " before";
                break;
            }
            case ObselKind::user:
                if (!domain_.feedback_index(o.feedback))
                    add(field + ".feedback",
                        o.feedback == "silence" && domain_.silence
                            ? std::string("unknown feedback 'silence': in this domain's feedback "
                                          "block, silence is the value of no answer, not a "
                                          "feedback an answer can give")
                            : "unknown feedback " + quoted(o.feedback) +
                                  did_you_mean(
                                      o.feedback,
                                      names_of(domain_.feedback,
                                               [](const FeedbackValue& f) -> std::string_view {
                                                   return f.name;
                                               })));
                if (o.answers) {
                    const std::size_t j = *o.answers;
                    if (j >= k)
                        add(field + ".answers",
                            "names obsel " + std::to_string(j) + ", which does not come before it");
                    else if (trace_.obsels[j].kind != ObselKind::robot)
                        add(field + ".answers",
                            "obsel " + std::to_string(j) + " is not a robot action");
                } else if (!robot_before) {
                    add(field, "feedback with no robot action before it");
                }
                // The context must be known at the action the answer counts for: its situation.
                if (const auto j = answers.counts_for[k]; j && !unknown_at[*j].empty())
                    add(field, "feedback on " + quoted(trace_.obsels[*j].action) + " (obsel " +
                                   std::to_string(*j) + ") while context " + unknown_at[*j]);
                break;
            }
        }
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

bool has_unknown(const Situation& situation) {
    return std::find(situation.begin(), situation.end(), unknown_value) != situation.end();
}

std::vector<TraceError> validate_trace(const Trace& trace, const Domain& domain) {
    return Validator(trace, domain).run();
}

namespace {

// The one place that decides which obsels give feedback rewards: the rewards, and why each
// user obsel that gives none gives none.
struct Decided {
    std::vector<FeedbackReward> rewards;
    std::vector<TraceError> unrewarded;
};

Decided decide(const Trace& trace, const Domain& domain, const FeedbackOptions& options) {
    Decided out;
    const auto activity = domain.activity_index(trace.activity);
    if (!activity) return out;
    const Schema schema(domain, *activity);
    const Activity& act = schema.activity();
    const std::size_t n = trace.obsels.size();
    const Answers answers = assign_answers(trace);

    // The situation at each robot obsel, and whether every context attribute was set by then. A
    // profile value the trace does not give is unknown_value, not missing.
    Situation situation(schema.size(), 0);
    std::vector<bool> known(schema.size(), false);
    for (std::size_t i = 0; i < schema.profile_size(); ++i) {
        situation[i] = unknown_value;
        known[i] = true;
    }
    for (const auto& [name, value] : trace.profile)
        if (const auto i = schema.find(name))
            situation[*i] = static_cast<std::uint8_t>(*schema.attribute(*i).value_index(value));
    std::vector<Situation> situation_at(n);
    std::vector<bool> known_at(n, false);
    for (std::size_t k = 0; k < n; ++k) {
        const Obsel& o = trace.obsels[k];
        if (o.kind == ObselKind::env) {
            for (const auto& [name, value] : o.attrs)
                if (const auto i = schema.find(name); i && !schema.is_profile(*i)) {
                    situation[*i] =
                        static_cast<std::uint8_t>(*schema.attribute(*i).value_index(value));
                    known[*i] = true;
                }
        } else if (o.kind == ObselKind::robot) {
            situation_at[k] = situation;
            known_at[k] = std::all_of(known.begin(), known.end(), [](bool b) { return b; });
        }
    }

    auto reward = [&](std::size_t robot, std::size_t from, std::size_t feedback, double value) {
        FeedbackReward r;
        r.activity = *activity;
        r.situation = situation_at[robot];
        r.action = *act.action_index(trace.obsels[robot].action);
        r.feedback = feedback;
        r.value = value;
        r.trace = trace.id;
        r.user = trace.user;
        r.obsel = from;
        r.obsels_between = from == robot ? 0 : from - robot - 1;
        out.rewards.push_back(std::move(r));
    };
    auto field = [](std::size_t k) { return "obsels[" + std::to_string(k) + "]"; };

    // Silence: with a window and a silence value, an action whose answer came that long after
    // it, or that has no answer while the trace's last obsel is that long after it. Only times
    // decide; an action (or answer, or last obsel) without one gets no silence.
    const bool windowed = options.answer_window_seconds && domain.silence;
    const std::optional<double> last_time =
        n > 0 ? seconds_of(trace.obsels.back().at) : std::nullopt;
    std::vector<bool> late_answer(n, false);
    for (std::size_t k = 0; k < n; ++k) {
        const Obsel& o = trace.obsels[k];
        if (o.kind == ObselKind::robot) {
            if (!windowed || !known_at[k]) continue;
            const auto at = seconds_of(o.at);
            const auto answer = answers.answered_by[k];
            const auto then = answer ? seconds_of(trace.obsels[*answer].at) : last_time;
            if (!at || !then || *then - *at < *options.answer_window_seconds) continue;
            if (answer) late_answer[*answer] = true;
            reward(k, k, FeedbackReward::silence, *domain.silence);
        } else if (o.kind == ObselKind::user) {
            const auto j = answers.counts_for[k];
            if (j && !late_answer[k]) {
                const std::size_t feedback = *domain.feedback_index(o.feedback);
                reward(*j, k, feedback, domain.feedback[feedback].value);
                continue;
            }
            std::string why;
            if (j) {
                why = "an answer " +
                      seconds_text(*seconds_of(o.at) - *seconds_of(trace.obsels[*j].at)) +
                      " seconds after obsel " + std::to_string(*j) +
                      ", not within the answer window of " +
                      seconds_text(*options.answer_window_seconds) + " seconds; obsel " +
                      std::to_string(*j) + " gets the silence value instead";
            } else if (o.answers && *o.answers < k && answers.answered_by[*o.answers]) {
                why = "an answer to obsel " + std::to_string(*o.answers) + ", which obsel " +
                      std::to_string(*answers.answered_by[*o.answers]) + " already answered";
            } else {
                why = "an answer with no unanswered robot action before it";
            }
            out.unrewarded.push_back({field(k), why + "; it gives no feedback reward"});
        }
    }
    // In the order of the obsels they come from.
    std::stable_sort(
        out.rewards.begin(), out.rewards.end(),
        [](const FeedbackReward& a, const FeedbackReward& b) { return a.obsel < b.obsel; });
    return out;
}

} // namespace

std::vector<FeedbackReward> extract_feedback_rewards(const Trace& trace, const Domain& domain,
                                                     const FeedbackOptions& options) {
    return decide(trace, domain, options).rewards;
}

std::vector<TraceError> unrewarded_answers(const Trace& trace, const Domain& domain,
                                           const FeedbackOptions& options) {
    return decide(trace, domain, options).unrewarded;
}

std::string_view feedback_name(const FeedbackReward& reward, const Domain& domain) {
    return reward.is_silence() ? std::string_view("silence")
                               : std::string_view(domain.feedback[reward.feedback].name);
}

} // namespace rapport
