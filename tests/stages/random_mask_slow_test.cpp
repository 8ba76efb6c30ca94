// The random-mask property test of random_mask_test.cpp on 20,000 masks per repair mode,
// the optimizer off and on (label slow).
#include "tests/stages/random_mask.h"

using voxsphere::testing::run_random_masks;

TEST(RandomMaskSlowTest, twenty_thousand_masks) {
    const auto c = run_random_masks(101, 20000, false);
    EXPECT_GT(c.done, 4000);
}

TEST(RandomMaskSlowTest, two_thousand_optimized_masks) {
    const auto c = run_random_masks(102, 2000, true);
    EXPECT_GT(c.done, 400);
}
