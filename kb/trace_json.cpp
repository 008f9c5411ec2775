#include "kb/trace_json.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <optional>
#include <vector>

namespace rapport::kb {

namespace {

using json = nlohmann::json;

struct Bad {
    TraceError error;
};

[[noreturn]] void bad(std::string field, std::string message) {
    throw Bad{{std::move(field), std::move(message)}};
}

// nlohmann's parser keeps its own stack, but destroying a deeply nested value recurses:
// refuse deep nesting before parsing.
void check_depth(std::string_view line) {
    std::size_t depth = 0;
    bool in_string = false;
    for (std::size_t i = 0; i < line.size(); ++i) {
        const char c = line[i];
        if (in_string) {
            if (c == '\\')
                ++i;
            else if (c == '"')
                in_string = false;
        } else if (c == '"') {
            in_string = true;
        } else if (c == '{' || c == '[') {
            if (++depth > max_json_depth)
                bad("", "JSON nested deeper than " + std::to_string(max_json_depth) + " levels");
        } else if (c == '}' || c == ']') {
            if (depth > 0) --depth;
        }
    }
}

const json& member(const json& object, const std::string& key, const std::string& field) {
    const auto it = object.find(key);
    if (it == object.end()) bad(field.empty() ? key : field + "." + key, "missing");
    return *it;
}

std::string string_of(const json& value, const std::string& field) {
    if (!value.is_string())
        bad(field, std::string("expected a string, found ") + value.type_name());
    return value.get<std::string>();
}

// What a JSON value is, for a message: the number as written, or its type.
std::string found(const json& value) {
    return value.is_number() ? value.dump() : std::string(value.type_name());
}

// A probability: a finite number in [0, 1].
double probability_of(const json& value, const std::string& field) {
    const char* const expected = "expected a number from 0 to 1, found ";
    if (!value.is_number()) bad(field, expected + found(value));
    const double p = value.get<double>();
    if (!(p >= 0 && p <= 1)) bad(field, expected + found(value));
    return p;
}

// An index into the trace's obsels: a non-negative integer (1.0 is one too).
std::size_t index_of(const json& value, const std::string& field) {
    const char* const expected = "expected the index of an obsel (an integer from 0), found ";
    if (value.is_number_unsigned()) return value.get<std::size_t>();
    if (value.is_number_float()) {
        const double d = value.get<double>();
        if (d >= 0 && d < 9.0e15 && d == static_cast<double>(static_cast<std::size_t>(d)))
            return static_cast<std::size_t>(d);
    }
    bad(field, expected + found(value));
}

void only_keys(const json& object, std::initializer_list<const char*> keys,
               const std::string& field) {
    for (const auto& item : object.items()) {
        const std::string& key = item.key();
        if (std::none_of(keys.begin(), keys.end(), [&](const char* k) { return key == k; }))
            bad(field.empty() ? key : field + "." + key, "unknown field");
    }
}

std::vector<std::pair<std::string, std::string>> pairs_of(const json& object,
                                                          const std::string& field) {
    if (!object.is_object())
        bad(field, std::string("expected an object, found ") + object.type_name());
    std::vector<std::pair<std::string, std::string>> out;
    for (const auto& [key, value] : object.items())
        out.emplace_back(key, string_of(value, field + "." + key));
    return out;
}

Obsel obsel_of(const json& o, const std::string& field) {
    if (!o.is_object()) bad(field, std::string("expected an object, found ") + o.type_name());
    Obsel out;
    const std::string kind = string_of(member(o, "kind", field), field + ".kind");
    if (o.contains("at")) out.at = string_of(o["at"], field + ".at");
    if (o.contains("subject")) out.subject = string_of(o["subject"], field + ".subject");
    const auto known = obsel_kind_named(kind);
    if (!known)
        bad(field + ".kind",
            "unknown kind '" + kind.substr(0, 64) + "'; expected " + obsel_kind_list());
    out.kind = *known;
    switch (out.kind) {
    case ObselKind::env:
        only_keys(o, {"kind", "at", "subject", "attrs"}, field);
        out.attrs = pairs_of(member(o, "attrs", field), field + ".attrs");
        break;
    case ObselKind::robot:
        only_keys(o, {"kind", "at", "subject", "action", "probability"}, field);
        out.action = string_of(member(o, "action", field), field + ".action");
        if (o.contains("probability"))
            out.probability = probability_of(o["probability"], field + ".probability");
        break;
    case ObselKind::user:
        only_keys(o, {"kind", "at", "subject", "feedback", "answers"}, field);
        out.feedback = string_of(member(o, "feedback", field), field + ".feedback");
        if (o.contains("answers")) out.answers = index_of(o["answers"], field + ".answers");
        break;
    }
    return out;
}

// Builds a line's JSON value as nlohmann's parser does, but refuses a key given twice in one
// object, at any level: nlohmann keeps the last one silently, and a trace that says two things
// should be neither. (nlohmann's parse callback could see the keys too, but its parser then
// rescans the enclosing array at the end of every object: quadratic in the array's length.)
class TraceBuilder {
public:
    explicit TraceBuilder(json& root)
        : root_(root) {}

    // Where the key given twice is (`obsels[1].attrs.noise`), once parsing stopped at it.
    const std::optional<std::string>& duplicate() const { return duplicate_; }

    bool null() { return put(nullptr); }
    bool boolean(bool value) { return put(value); }
    bool number_integer(json::number_integer_t value) { return put(value); }
    bool number_unsigned(json::number_unsigned_t value) { return put(value); }
    bool number_float(json::number_float_t value, const json::string_t&) { return put(value); }
    bool string(json::string_t& value) { return put(std::move(value)); }
    bool binary(json::binary_t& value) { return put(json::binary(std::move(value))); }
    bool start_object(std::size_t) { return open(json::object()); }
    bool start_array(std::size_t) { return open(json::array()); }
    bool end_object() { return close(); }
    bool end_array() { return close(); }
    bool key(json::string_t& key) {
        if (open_.back()->contains(key)) {
            duplicate_ = path() + (path().empty() ? "" : ".") + key;
            return false;
        }
        key_ = std::move(key);
        return true;
    }
    // Thrown as it comes, as json::parse does, so that the caller reports it the same way.
    template <typename Exception>
    bool parse_error(std::size_t, const std::string&, const Exception& e) {
        throw e;
    }

private:
    // The slot the next value goes in: the root, the end of an array, or an object's key.
    json& slot() {
        if (open_.empty()) return root_;
        json& parent = *open_.back();
        if (parent.is_array()) {
            parent.push_back(nullptr);
            return parent.back();
        }
        return parent[key_];
    }
    bool put(json value) {
        slot() = std::move(value);
        return true;
    }
    bool open(json container) {
        std::string step;
        if (!open_.empty())
            step =
                open_.back()->is_array() ? "[" + std::to_string(open_.back()->size()) + "]" : key_;
        json& at = slot();
        at = std::move(container);
        // Stays put while it is open: its parent grows only after it is closed.
        open_.push_back(&at);
        steps_.push_back(std::move(step));
        return true;
    }
    bool close() {
        open_.pop_back();
        steps_.pop_back();
        return true;
    }
    std::string path() const {
        std::string out;
        for (const auto& step : steps_) {
            if (!out.empty() && !step.starts_with('[')) out += '.';
            out += step;
        }
        return out;
    }

    json& root_;
    std::vector<json*> open_;        // the objects and arrays being read, outermost first
    std::vector<std::string> steps_; // the key or [index] of each in its parent
    std::string key_;                // the key of the next value, in an object
    std::optional<std::string> duplicate_;
};

} // namespace

std::string line_too_long_message() {
    return "line longer than " + std::to_string(max_trace_line_bytes >> 20) +
           " MiB, the limit of one trace";
}

std::variant<Trace, TraceError> parse_trace_line(std::string_view line) {
    try {
        if (line.size() > max_trace_line_bytes) bad("", line_too_long_message());
        check_depth(line);
        json j;
        TraceBuilder builder(j);
        json::sax_parse(line.begin(), line.end(), &builder);
        if (builder.duplicate())
            bad(*builder.duplicate(), "key given twice; each key of an object goes once");
        if (!j.is_object()) bad("", std::string("expected a JSON object, found ") + j.type_name());
        only_keys(j, {"trace", "user", "activity", "profile", "obsels"}, "");
        Trace t;
        t.id = string_of(member(j, "trace", ""), "trace");
        t.user = string_of(member(j, "user", ""), "user");
        t.activity = string_of(member(j, "activity", ""), "activity");
        // A profile attribute given as null is unknown (docs/formats.md#traces).
        const json& profile = member(j, "profile", "");
        if (!profile.is_object())
            bad("profile", std::string("expected an object, found ") + profile.type_name());
        for (const auto& [key, value] : profile.items())
            if (value.is_null())
                t.null_profile.push_back(key);
            else
                t.profile.emplace_back(key, string_of(value, "profile." + key));
        const json& obsels = member(j, "obsels", "");
        if (!obsels.is_array())
            bad("obsels", std::string("expected an array, found ") + obsels.type_name());
        for (std::size_t i = 0; i < obsels.size(); ++i)
            t.obsels.push_back(obsel_of(obsels[i], "obsels[" + std::to_string(i) + "]"));
        return t;
    } catch (const Bad& b) {
        return b.error;
    } catch (const json::parse_error& e) {
        // nlohmann says "[json.exception.parse_error.101] parse error at line 1, column 5: ...".
        std::string what = e.what();
        const auto colon = what.find("column ");
        return TraceError{
            "", "malformed JSON at byte " + std::to_string(e.byte) +
                    (colon == std::string::npos ? "" : what.substr(what.find(':', colon)))};
    } catch (const json::exception& e) {
        return TraceError{"", std::string("malformed JSON: ") + e.what()};
    }
}

std::string to_json_line(const Trace& t) {
    using ordered = nlohmann::ordered_json;
    ordered j;
    j["trace"] = t.id;
    j["user"] = t.user;
    j["activity"] = t.activity;
    j["profile"] = ordered::object();
    for (const auto& [k, v] : t.profile)
        j["profile"][k] = v;
    for (const auto& k : t.null_profile)
        j["profile"][k] = nullptr;
    j["obsels"] = ordered::array();
    for (const auto& o : t.obsels) {
        ordered x;
        x["kind"] = obsel_kind_name(o.kind);
        if (!o.at.empty()) x["at"] = o.at;
        if (!o.subject.empty()) x["subject"] = o.subject;
        if (o.kind == ObselKind::env) {
            x["attrs"] = ordered::object();
            for (const auto& [k, v] : o.attrs)
                x["attrs"][k] = v;
        } else if (o.kind == ObselKind::robot) {
            x["action"] = o.action;
            // nlohmann writes a double in its shortest form that reads back the same.
            if (o.probability) x["probability"] = *o.probability;
        } else {
            x["feedback"] = o.feedback;
            if (o.answers) x["answers"] = *o.answers;
        }
        j["obsels"].push_back(std::move(x));
    }
    return j.dump();
}

void canonicalize(Trace& trace, const Domain& domain) {
    auto by_declaration = [](std::vector<std::pair<std::string, std::string>>& pairs,
                             const std::vector<Attribute>& declared) {
        auto rank = [&](const std::string& name) {
            for (std::size_t i = 0; i < declared.size(); ++i)
                if (declared[i].name == name) return i;
            return declared.size();
        };
        std::stable_sort(pairs.begin(), pairs.end(), [&](const auto& a, const auto& b) {
            return rank(a.first) < rank(b.first);
        });
    };
    by_declaration(trace.profile, domain.profile);
    trace.null_profile.clear(); // says no more than leaving the attribute out
    if (const auto a = domain.activity_index(trace.activity))
        for (auto& o : trace.obsels)
            if (o.kind == ObselKind::env) by_declaration(o.attrs, domain.activities[*a].context);
}

} // namespace rapport::kb
