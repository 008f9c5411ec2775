# The command line. Only this folder prints to the terminal or exits the process.
add_executable(rapport
    check.cpp
    cli.cpp
    compile.cpp
    fmt.cpp
    ingest.cpp
    kb.cpp
    learn.cpp
    main.cpp
    policy.cpp
    simulate.cpp
    situations.cpp)
target_compile_definitions(rapport PRIVATE RAPPORT_VERSION="${PROJECT_VERSION}")
target_link_libraries(rapport PRIVATE rapport_engine rapport_grammar rapport_kb rapport_rules CLI11::CLI11
                                      nlohmann_json::nlohmann_json Threads::Threads)
