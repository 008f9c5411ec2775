# The planner: state space, reward compiler, MDP solvers, the per-situation planner.
rapport_library(rapport_engine
    behaviour_diff.cpp
    compiler.cpp
    dynamics.cpp
    evaluate.cpp
    explore.cpp
    mdp.cpp
    npy.cpp
    profile_completion.cpp
    planner.cpp
    simulator.cpp
    solver.cpp
    state_space.cpp)
target_link_libraries(rapport_engine PUBLIC rapport_rules rapport_learn Eigen3::Eigen PRIVATE rapport_kb)
