# A robot's own program, built against an installed Rapport (see README, "As a library").
cmake_minimum_required(VERSION 3.25)
project(robot_app LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(Rapport 0.1 REQUIRED)
add_executable(robot_app main.cpp)
target_link_libraries(robot_app PRIVATE Rapport::engine)
