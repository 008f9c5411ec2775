#include "grammar/lowering.hpp"

#include "grammar/limits.hpp"

#include <charconv>
#include <cmath>

namespace rapport::grammar {

bool Lowering::check_name(const ast::Identifier& id) {
    if (id.name.size() <= max_identifier_bytes) return true;
    error(id, "name is " + std::to_string(id.name.size()) + " bytes long; the limit is " +
                  std::to_string(max_identifier_bytes));
    return false;
}

std::optional<double> Lowering::unit_value(const ast::Number& number, std::string_view what) {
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
    if (out_of_range || !std::isfinite(value) || value < -1.0 || value > 1.0) {
        const std::string shown = text.size() > 24 ? text.substr(0, 20) + "..." : text;
        error(number, std::string(what) + " " + shown + " is outside [-1, 1]");
        return std::nullopt;
    }
    return value == 0.0 ? 0.0 : value; // no negative zero in the model
}

} // namespace rapport::grammar
