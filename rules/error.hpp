// The error policy (after DuckDB's): mistakes in the user's input are diagnostics, returned as
// data; only failures that end the operation are thrown.
#pragma once

#include <stdexcept>

namespace rapport {

// Reading or writing a file or a database failed (exit code 3 at the command line).
class IoError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

} // namespace rapport
