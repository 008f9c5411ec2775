# The public API for a robot's own program (include/rapport/robot.hpp, the only installed
# header): everything it uses is linked privately, so no internal type reaches its users.
add_library(rapport_robot robot.cpp)
add_library(Rapport::robot ALIAS rapport_robot)
target_include_directories(rapport_robot PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(rapport_robot
    PRIVATE rapport_engine rapport_learn rapport_kb rapport_grammar rapport_rules)
