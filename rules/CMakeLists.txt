# The core model: depends on no other folder and no third-party library.
rapport_library(rapport_rules
    condition.cpp
    coverage.cpp
    diagnostic.cpp
    domain.cpp
    generate.cpp
    learn_dynamics.cpp
    printable.cpp
    rule_base.cpp
    suggest.cpp
    trace.cpp)
