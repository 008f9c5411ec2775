# The decision service of `rapport serve` (docs/service.md): the robot API behind HTTP.
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
rapport_library(rapport_service service.cpp http.cpp client.cpp)
target_link_libraries(rapport_service
    PUBLIC rapport_robot rapport_engine nlohmann_json::nlohmann_json
    PRIVATE PkgConfig::HTTPLIB Threads::Threads)
