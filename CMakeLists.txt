cmake_minimum_required(VERSION 3.25)
project(Rapport VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(RAPPORT_BUILD_TESTS "Build the test suite" ON)

find_package(Boost 1.81 REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(fmt REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)

add_compile_options(-Wall -Wextra -Wpedantic)

# Every folder is one library; the build enforces that dependencies point one way:
# rules <- grammar <- {kb, engine} <- apps.
function(rapport_library name)
    add_library(${name} ${ARGN})
    add_library(Rapport::${name} ALIAS ${name})
    target_include_directories(${name} PUBLIC
        $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
        $<INSTALL_INTERFACE:include/rapport>)
endfunction()

add_subdirectory(rules)
add_subdirectory(grammar)
add_subdirectory(kb)
add_subdirectory(apps)

if(RAPPORT_BUILD_TESTS)
    enable_testing()
    add_subdirectory(tests)
endif()
