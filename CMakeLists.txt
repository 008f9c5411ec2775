cmake_minimum_required(VERSION 3.25)
project(Rapport VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(RAPPORT_BUILD_TESTS "Build the test suite" ON)
option(RAPPORT_BUILD_BENCH "Build the benchmarks (needs Google Benchmark)" ON)

find_package(Boost 1.81 REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(fmt REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(Threads REQUIRED)

add_compile_options(-Wall -Wextra -Wpedantic)

# Every folder is one library; the build enforces that dependencies point one way:
# rules <- grammar <- kb <- learn <- engine <- robot <- service <- apps.
# Their headers are internal: only robot/include/ is installed (see Installation below).
include(GNUInstallDirs)
function(rapport_library name)
    add_library(${name} ${ARGN})
    add_library(Rapport::${name} ALIAS ${name})
    target_include_directories(${name} PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
endfunction()

add_subdirectory(rules)
add_subdirectory(grammar)
add_subdirectory(kb)
add_subdirectory(learn)
add_subdirectory(engine)
add_subdirectory(robot)
add_subdirectory(service)
add_subdirectory(apps)
if(RAPPORT_BUILD_BENCH)
    add_subdirectory(bench)
endif()

# Installation: the command, the public API (robot/include/, the only headers installed) and a
# CMake package so that find_package(Rapport) gives Rapport::robot. The internal libraries'
# static archives are installed too, since the robot's archive needs them at link time, but
# not their headers: they are exported only as what Rapport::robot links.
include(CMakePackageConfigHelpers)
set(rapport_internal_libraries rapport_rules rapport_grammar rapport_kb rapport_learn rapport_engine)
set_target_properties(rapport_robot PROPERTIES EXPORT_NAME robot)
install(TARGETS rapport_robot ${rapport_internal_libraries} EXPORT RapportTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(TARGETS rapport RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY robot/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT RapportTargets NAMESPACE Rapport:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/Rapport)
configure_package_config_file(cmake/RapportConfig.cmake.in ${PROJECT_BINARY_DIR}/RapportConfig.cmake
                              INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/Rapport
                              PATH_VARS CMAKE_INSTALL_INCLUDEDIR)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/RapportConfigVersion.cmake COMPATIBILITY SameMajorVersion)
install(FILES ${PROJECT_BINARY_DIR}/RapportConfig.cmake ${PROJECT_BINARY_DIR}/RapportConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/Rapport)

option(RAPPORT_FUZZ "Build the libFuzzer targets (clang, the fuzz preset)" OFF)
if(RAPPORT_FUZZ)
    add_subdirectory(tests/fuzz)
endif()

if(RAPPORT_BUILD_TESTS)

    enable_testing()
    add_subdirectory(tests)
endif()
