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

# Every script answers --help at once (tests/scripts/help.sh).
add_test(NAME scripts/help COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/scripts/help.sh ${PROJECT_SOURCE_DIR})
# scripts/personal hidden on a small run, with and without --learn-true-profile.
add_test(NAME scripts/personal COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/scripts/personal.sh
                                       ${PROJECT_SOURCE_DIR} $<TARGET_FILE:rapport>)

# The HTTP service, driven through the Python client (clients/python/) against a real server.
find_package(Python3 COMPONENTS Interpreter)
if(Python3_Interpreter_FOUND)
    foreach(script api:test_service.py kill9:kill9.py via:via.py)
        string(REPLACE ":" ";" parts ${script})
        list(GET parts 0 test_name)
        list(GET parts 1 test_file)
        add_test(NAME service/${test_name}
                 COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/service/${test_file}
                         --rapport $<TARGET_FILE:rapport> --examples ${PROJECT_SOURCE_DIR}/examples)
    endforeach()
    set_tests_properties(service/api service/kill9 PROPERTIES TIMEOUT 300)
    set_tests_properties(service/via PROPERTIES TIMEOUT 300)
endif()
