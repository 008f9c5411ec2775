// The Eigen types of the engine, named once.
#pragma once

#include <Eigen/Core>
#include <Eigen/SparseCore>

namespace rapport::engine {

// R: states x actions, row-major so that one state's actions are contiguous.
using RewardTable = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
// Which actions are allowed in which state; same shape as RewardTable.
using ValidMask = Eigen::Array<bool, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Values = Eigen::VectorXd;       // V, one per state
using ChoiceValues = Eigen::VectorXd; // Q, one per (state, valid action) choice
// T: one row per choice, one column per next state, the probabilities as values.
using Transitions = Eigen::SparseMatrix<double, Eigen::RowMajor, std::int64_t>;

} // namespace rapport::engine
