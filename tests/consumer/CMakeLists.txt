# A robot's own program, built against an installed Rapport only (see README, "As a library").
cmake_minimum_required(VERSION 3.25)
project(robot_app LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(Rapport 0.1 REQUIRED)

# The public API is the only header Rapport installs: a program that could reach an internal
# one (rules/, engine/, ...) would build today and break with the next release.
file(GLOB_RECURSE installed RELATIVE "${Rapport_INCLUDE_DIR}" "${Rapport_INCLUDE_DIR}/*")
if(NOT installed STREQUAL "rapport/robot.hpp")
    message(FATAL_ERROR "${Rapport_INCLUDE_DIR} holds headers other than rapport/robot.hpp")
endif()

add_executable(robot_app main.cpp)
target_link_libraries(robot_app PRIVATE Rapport::robot)
