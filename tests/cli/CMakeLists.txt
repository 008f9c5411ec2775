# CLI golden cases: cases/NAME/cmd, its input files, and cases/NAME/expect.
file(GLOB cli_cases LIST_DIRECTORIES true ${CMAKE_CURRENT_SOURCE_DIR}/cases/*)
foreach(case_dir ${cli_cases})
    get_filename_component(case_name ${case_dir} NAME)
    add_test(NAME cli/${case_name}
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/run_case.sh $<TARGET_FILE:rapport>
                     ${case_dir} ${PROJECT_SOURCE_DIR})
endforeach()
