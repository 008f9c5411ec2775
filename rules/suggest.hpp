// "Did you mean ...?" for unknown names.
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace rapport {

// The candidate closest to `name` by edit distance, if it is close enough to be a likely typo;
// empty otherwise.
std::string closest_name(std::string_view name, const std::vector<std::string_view>& candidates);

// "; did you mean 'x'?" or "".
std::string did_you_mean(std::string_view name, const std::vector<std::string_view>& candidates);

} // namespace rapport
