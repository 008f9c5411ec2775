// The fuzz targets' bodies. Each takes one input, must never crash, hang or leak on it, and
// traps where an invariant breaks (a round trip that does not give back what was read). Built
// as libFuzzer targets by the fuzz preset, and as a replayer of the corpus and regression cases
// in the ordinary suite.
#pragma once

#include <cstddef>
#include <cstdint>

namespace rapport::fuzz {

int domain(const std::uint8_t* data, std::size_t size);
int rules(const std::uint8_t* data, std::size_t size);
int traces(const std::uint8_t* data, std::size_t size);

} // namespace rapport::fuzz
