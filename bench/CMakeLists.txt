# The benchmark suite (issue 8): one program, Google Benchmark, figures judged as ratios.
find_package(benchmark REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib) # the service's clients (issue 20)
add_executable(rapport_bench bench.cpp service_load.cpp)
target_link_libraries(rapport_bench PRIVATE rapport_engine rapport_kb rapport_grammar
                      benchmark::benchmark PkgConfig::HTTPLIB nlohmann_json::nlohmann_json
                      Threads::Threads)
target_include_directories(rapport_bench PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(rapport_bench PRIVATE RAPPORT_EXE="$<TARGET_FILE:rapport>"
                           RAPPORT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(rapport_bench rapport)
