rapport_test(test_engine test_engine.cpp test_cyclic.cpp test_simulator.cpp test_behaviour_diff.cpp
    test_explore.cpp test_evaluate.cpp test_profile_completion.cpp test_hidden_and_own.cpp)
target_link_libraries(test_engine PRIVATE rapport_engine rapport_grammar rapport_kb)
