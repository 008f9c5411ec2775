# The command line. Only this folder prints to the terminal or exits the process.
add_executable(rapport
    check.cpp
    cli.cpp
    compile.cpp
    diff.cpp
    evaluate.cpp
    fmt.cpp
    gen.cpp
    ingest.cpp
    kb.cpp
    learn.cpp
    learn_dynamics.cpp
    main.cpp
    policy.cpp
    review.cpp
    serve.cpp
    simulate.cpp
    situations.cpp)
# libedit (BSD) for the review console's line editing; readline would make the program GPL.
find_path(EDITLINE_INCLUDE_DIR editline/readline.h REQUIRED)
find_library(EDITLINE_LIBRARY edit REQUIRED)
target_include_directories(rapport PRIVATE ${EDITLINE_INCLUDE_DIR})
target_link_libraries(rapport PRIVATE ${EDITLINE_LIBRARY})
target_compile_definitions(rapport
 PRIVATE RAPPORT_VERSION="${PROJECT_VERSION}")
target_link_libraries(rapport PRIVATE rapport_service rapport_engine rapport_learn rapport_grammar rapport_kb rapport_rules CLI11::CLI11
                                      nlohmann_json::nlohmann_json Threads::Threads)
