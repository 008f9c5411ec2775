#include "apps/situations.hpp"

#include "rules/suggest.hpp"

#include <limits>

namespace rapport::cli {

PartialSituation parse_state(const std::string& text, const Schema& schema) {
    PartialSituation out(schema.size());
    std::size_t at = 0;
    while (at < text.size()) {
        std::size_t end = text.find(',', at);
        if (end == std::string::npos) end = text.size();
        const std::string item = text.substr(at, end - at);
        at = end + 1;
        if (item.empty()) continue;
        const auto eq = item.find('=');
        if (eq == std::string::npos)
            throw UsageError("--state: expected attribute=value, found '" + item + "'");
        const std::string name = item.substr(0, eq);
        const std::string value = item.substr(eq + 1);
        const auto i = schema.find(name);
        if (!i) {
            std::vector<std::string_view> names;
            for (std::size_t k = 0; k < schema.size(); ++k)
                names.push_back(schema.attribute(k).name);
            throw UsageError("--state: unknown attribute '" + name + "'" +
                             did_you_mean(name, names));
        }
        const Attribute& a = schema.attribute(*i);
        const auto v = a.value_index(value);
        if (!v)
            throw UsageError("--state: unknown value '" + value + "' for attribute '" + name + "'" +
                             did_you_mean(value, std::vector<std::string_view>(a.values.begin(),
                                                                               a.values.end())));
        if (out[*i]) throw UsageError("--state: attribute '" + name + "' given twice");
        out[*i] = static_cast<std::uint8_t>(*v);
    }
    return out;
}

std::uint64_t count_open(const PartialSituation& partial, const Schema& schema) {
    std::uint64_t n = 1;
    for (std::size_t i = 0; i < schema.size(); ++i) {
        if (partial[i]) continue;
        const std::uint64_t k = schema.cardinality(i);
        if (n > std::numeric_limits<std::uint64_t>::max() / k)
            return std::numeric_limits<std::uint64_t>::max();
        n *= k;
    }
    return n;
}

void for_each_situation(const PartialSituation& partial, const Schema& schema,
                        const std::function<void(const Situation&)>& visit) {
    Situation s(schema.size());
    for (std::size_t i = 0; i < schema.size(); ++i)
        s[i] = partial[i].value_or(0);
    while (true) {
        visit(s);
        std::size_t i = schema.size();
        while (i-- > 0) {
            if (partial[i]) continue;
            if (++s[i] < schema.cardinality(i)) break;
            s[i] = 0;
        }
        if (i == static_cast<std::size_t>(-1)) return;
    }
}

} // namespace rapport::cli

namespace rapport::cli {

nlohmann::ordered_json policy_json(const Schema& schema, const Situation& s,
                                   const std::vector<std::vector<std::size_t>>& best) {
    using json = nlohmann::ordered_json;
    const Activity& activity = schema.activity();
    json item, values, chosen, ties;
    for (std::size_t i = 0; i < schema.size(); ++i)
        values[schema.attribute(i).name] = schema.attribute(i).values[s[i]];
    for (std::size_t p = 0; p < best.size(); ++p) {
        const std::string& phase = activity.phases[p].name;
        chosen[phase] =
            best[p].empty() ? json(nullptr) : json(activity.actions[best[p].front()].name);
        if (best[p].size() > 1)
            for (const std::size_t a : best[p])
                ties[phase].push_back(activity.actions[a].name);
    }
    item["situation"] = values;
    item["actions"] = chosen;
    if (!ties.empty()) item["ties"] = ties;
    return item;
}

} // namespace rapport::cli
