// libFuzzer target: random small masks (≤ 16³) through extract → repair → surface → topology,
// checked by fuzz::mask_property (fuzz/mask_decode.h); a violation aborts, which libFuzzer
// reports as a finding (tests/stages/fuzz_regression_test.cpp replays findings).
#include <cstdio>
#include <cstdlib>

#include "fuzz/mask_decode.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string violation = voxsphere::fuzz::mask_property(data, size);
    if (!violation.empty()) {
        std::fprintf(stderr, "property violated: %s\n", violation.c_str());
        std::abort();
    }
    return 0;
}
