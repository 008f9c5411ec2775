# Text <-> model: the Spirit X3 parsers, lowering with semantic checks, the canonical printer.
rapport_library(rapport_grammar
    attach_comments.cpp
    domain_grammar.cpp
    file_io.cpp
    load_source.cpp
    lowering.cpp
    parse_driver.cpp
    printer.cpp
    read_domain.cpp
    read_rules.cpp
    rules_grammar.cpp
    source_text.cpp)
target_link_libraries(rapport_grammar PUBLIC rapport_rules PRIVATE Boost::headers)
