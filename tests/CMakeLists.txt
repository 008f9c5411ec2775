find_package(doctest REQUIRED)

# One doctest executable per folder of tests/.
function(rapport_test name)
    add_executable(${name} ${ARGN} ${PROJECT_SOURCE_DIR}/tests/support/doctest_main.cpp)
    target_compile_definitions(${name} PRIVATE RAPPORT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
    target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
    target_link_libraries(${name} PRIVATE doctest::doctest)
    add_test(NAME ${name} COMMAND ${name})
endfunction()

add_subdirectory(rules)
add_subdirectory(grammar)
add_subdirectory(kb)
add_subdirectory(learn)
add_subdirectory(engine)
add_subdirectory(robot)
add_subdirectory(cli)
add_subdirectory(fuzz)

add_test(NAME install_and_consume
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR}
                 "${CMAKE_CXX_FLAGS}")
