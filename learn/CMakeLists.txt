# Learning: the learners a user picks, the experiment's baselines, and the session that feeds a
# rule file's learner from a knowledge base and keeps the file.
rapport_library(rapport_learn
    baselines.cpp
    direct.cpp
    exceptions.cpp
    generalised.cpp
    learner.cpp
    robust.cpp
    session.cpp)
target_link_libraries(rapport_learn PUBLIC rapport_rules PRIVATE rapport_grammar rapport_kb)
