// The one place that fixes the iterator, skipper and context types of every X3 rule.
#pragma once

#include "rules/diagnostic.hpp"

#include <boost/spirit/home/x3.hpp>
#include <boost/spirit/home/x3/support/ast/position_tagged.hpp>

#include <functional>
#include <type_traits>
#include <vector>

namespace rapport::grammar {

namespace x3 = boost::spirit::x3;

using iterator_type = const char*;

// Spaces, tabs, line ends and `#` comments. Comments are collected separately (comments.hpp);
// bytes >= 0x80 are only allowed inside comments and are rejected before parsing.
inline const auto skipper = x3::lit(' ') | x3::lit('\t') | x3::lit('\r') | x3::lit('\n') |
                            x3::lexeme['#' >> *(x3::char_ - '\n')];
using skipper_type = std::remove_cv_t<decltype(skipper)>;

// Spans of the nodes of one parse, by node id (x3::position_tagged::id_first).
class Positions {
public:
    explicit Positions(iterator_type base)
        : base_(base) {}
    void tag(x3::position_tagged& node, iterator_type first, iterator_type last) {
        node.id_first = node.id_last = static_cast<int>(spans_.size());
        spans_.push_back(
            {static_cast<std::uint32_t>(first - base_), static_cast<std::uint32_t>(last - base_)});
    }
    Span of(const x3::position_tagged& node) const {
        return node.id_first >= 0 && static_cast<std::size_t>(node.id_first) < spans_.size()
                   ? spans_[static_cast<std::size_t>(node.id_first)]
                   : Span{};
    }

private:
    iterator_type base_;
    std::vector<Span> spans_;
};

struct positions_tag;

// Rule ids derive from this so that every parsed node records its span.
struct annotate_position {
    template <typename T, typename Context>
    void on_success(iterator_type first, iterator_type last, T& node, const Context& context) {
        if constexpr (std::is_base_of_v<x3::position_tagged, T>)
            x3::get<positions_tag>(context).get().tag(node, first, last);
    }
};

using phrase_context_type = x3::phrase_parse_context<skipper_type>::type;
using context_type =
    x3::context<positions_tag, std::reference_wrapper<Positions>, phrase_context_type>;

} // namespace rapport::grammar
