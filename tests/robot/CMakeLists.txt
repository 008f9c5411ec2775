rapport_test(test_robot test_robot.cpp)
# The API through its public header; the internal libraries only to check what it stored.
target_link_libraries(test_robot PRIVATE rapport_robot rapport_kb rapport_engine rapport_grammar)
