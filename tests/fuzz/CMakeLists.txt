# Fuzzing (issue 9): the targets' bodies, replayed over the seed corpus and the regression
# cases in the ordinary suite, and built as libFuzzer targets by the fuzz preset (clang-14).
add_library(rapport_fuzz_targets STATIC targets.cpp)
target_include_directories(rapport_fuzz_targets PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(rapport_fuzz_targets PRIVATE RAPPORT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(rapport_fuzz_targets PUBLIC rapport_grammar rapport_kb)

if(RAPPORT_FUZZ)
    foreach(target domain rules traces)
        add_executable(fuzz_${target} targets.cpp)
        target_include_directories(fuzz_${target} PRIVATE ${PROJECT_SOURCE_DIR})
        target_compile_definitions(fuzz_${target} PRIVATE RAPPORT_LIBFUZZER=${target}
                                   RAPPORT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
        target_link_libraries(fuzz_${target} PRIVATE rapport_grammar rapport_kb)
        target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
    endforeach()
else()
    add_executable(fuzz_replay replay.cpp)
    target_link_libraries(fuzz_replay PRIVATE rapport_fuzz_targets)
    set(golden ${PROJECT_SOURCE_DIR}/tests/grammar/golden)
    file(GLOB domains ${golden}/*.domain ${PROJECT_SOURCE_DIR}/examples/*/*.domain)
    file(GLOB rules ${golden}/*.rules ${PROJECT_SOURCE_DIR}/examples/*/*.rules)
    file(GLOB traces ${PROJECT_SOURCE_DIR}/tests/cli/cases/*/*.jsonl)
    add_test(NAME fuzz_replay_domain COMMAND fuzz_replay domain ${domains}
             ${CMAKE_CURRENT_SOURCE_DIR}/regressions/domain)
    add_test(NAME fuzz_replay_rules COMMAND fuzz_replay rules ${rules}
             ${CMAKE_CURRENT_SOURCE_DIR}/regressions/rules)
    add_test(NAME fuzz_replay_traces COMMAND fuzz_replay traces ${traces}
             ${CMAKE_CURRENT_SOURCE_DIR}/regressions/traces)
endif()
