# The knowledge base: SQLite storage of traces, feedback rewards and learner state.
rapport_library(rapport_kb
    knowledge_base.cpp
    schema.cpp
    sqlite.cpp
    trace_json.cpp)
target_link_libraries(rapport_kb PUBLIC rapport_rules PRIVATE SQLite::SQLite3 nlohmann_json::nlohmann_json)
