rapport_test(test_kb test_kb.cpp test_crash.cpp test_concurrent.cpp test_sql_source.cpp
    test_out_of_memory.cpp test_migration.cpp test_open_traces.cpp test_unknown_profile.cpp)
target_link_libraries(test_kb PRIVATE rapport_kb rapport_grammar nlohmann_json::nlohmann_json)
target_compile_definitions(test_kb PRIVATE RAPPORT_BINARY="$<TARGET_FILE:rapport>")
add_dependencies(test_kb rapport)
