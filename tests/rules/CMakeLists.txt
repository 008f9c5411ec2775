rapport_test(test_rules test_matcher.cpp test_printable.cpp test_trace.cpp)
target_link_libraries(test_rules PRIVATE rapport_rules rapport_grammar)
