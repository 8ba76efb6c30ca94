// Replays inputs of the libFuzzer targets (fuzz/) in the normal build: the mask decoder of
// fuzz/mask_decode.h with the property of fuzz/mask_topology_fuzz.cpp (repair gives a ball; the
// surface is a sphere exactly when the voxel object is a ball without surface pinches), on small
// hand-written inputs and on every finding of scripts/fuzz.sh (issue #11), written out as bytes.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "engine/errors.h"
#include "io/image_io.h"
#include "tests/helpers.h"

#include "fuzz/mask_decode.h"

namespace {

using namespace voxsphere;
using fuzz::mask_property;

}  // namespace

TEST(FuzzRegressionTest, decoder_layout) {
    // flags 0x07: connectivity 26, repair minimal; sizes 2x1x1; voxels: first set.
    const auto d = fuzz::decode_mask(std::vector<uint8_t>{0x07, 1, 0, 0, 0x01}.data(), 5);
    EXPECT_EQ(d.connectivity, 26);
    EXPECT_EQ(d.repair, stages::RepairMode::minimal);
    EXPECT_EQ(d.image.frame.size, (std::array<int64_t, 3>{4, 3, 3}));
    EXPECT_EQ(d.image.labels[static_cast<size_t>(d.image.frame.linear(1, 1, 1))], 1);
    EXPECT_EQ(d.image.labels[static_cast<size_t>(d.image.frame.linear(2, 1, 1))], 0);
    // Sizes wrap modulo 16: at most 16 voxels per axis inside the margin.
    const auto big = fuzz::decode_mask(std::vector<uint8_t>{0, 255, 15, 16}.data(), 4);
    EXPECT_EQ(big.image.frame.size, (std::array<int64_t, 3>{18, 18, 3}));
}

TEST(FuzzRegressionTest, hand_written_masks_keep_the_property) {
    const std::vector<std::vector<uint8_t>> inputs = {
        {},                                      // nothing: empty mask
        {0x00, 0, 0, 0, 0x01},                   // one voxel
        {0x01, 2, 2, 2, 0xff, 0xff, 0xff, 0x07},  // a full 3³ cube, 26-connected
        {0x00, 1, 1, 1, 0x81},                   // two voxels at opposite corners of a 2³ block
        {0x01, 1, 1, 1, 0x81},                   // the same under 26-connectivity
        {0x06, 1, 1, 1, 0x7e},                   // two background voxels at opposite corners
        {0x00, 2, 2, 0, 0xef, 0x01},             // a 3x3 ring (handle), repair off
        {0x06, 2, 2, 0, 0xef, 0x01},             // the same ring, repair minimal
        {0x12, 2, 2, 2, 0xff, 0xdf, 0xff, 0x07},  // a 3³ cube with its centre missing, fill
    };
    for (const auto& bytes : inputs) {
        SCOPED_TRACE(::testing::PrintToString(bytes));
        EXPECT_EQ(mask_property(bytes.data(), bytes.size()), "");
    }
}

// image_read_fuzz finding 1: a NIfTI-1 header whose vox_offset is 1.89e25 (UBSan: float to
// integer conversion out of range in the truncation check). The finding's bytes had an Analyze
// magic and datatype 2; this is the same header, written out.
TEST(FuzzRegressionTest, nifti_with_a_huge_or_nan_vox_offset_is_an_io_error) {
    const auto dir = voxsphere::testing::scratch_dir("fuzz_regression_test");
    for (const float offset : {1.89199e25f, std::numeric_limits<float>::quiet_NaN(), -352.0f}) {
        std::string h(352, '\0');
        const int32_t sizeof_hdr = 348;
        std::memcpy(h.data(), &sizeof_hdr, 4);
        const int16_t dim[8] = {3, 6, 6, 6, 1, 1, 1, 1};
        std::memcpy(h.data() + 40, dim, sizeof dim);
        const int16_t datatype = 2, bitpix = 8;
        std::memcpy(h.data() + 70, &datatype, 2);
        std::memcpy(h.data() + 72, &bitpix, 2);
        const float pixdim[8] = {1, 1, 1, 1, 0, 0, 0, 0};
        std::memcpy(h.data() + 76, pixdim, sizeof pixdim);
        std::memcpy(h.data() + 108, &offset, 4);
        std::memcpy(h.data() + 344, "n+1", 4);
        const auto path = (dir / "offset.nii").string();
        std::ofstream(path, std::ios::binary) << h << std::string(216, '\1');
        SCOPED_TRACE(offset);
        try {
            (void)io::read_label_image(path);
            ADD_FAILURE() << "read a NIfTI file with vox_offset " << offset;
        } catch (const engine::IoError& e) {
            EXPECT_NE(std::string(e.what()).find(path + ": invalid NIfTI vox_offset"),
                      std::string::npos) << e.what();
        }
    }
}

// image_read_fuzz finding 2: a MetaImage whose ElementType ITK does not know made ITK throw
// itk::ExceptionObject out of read_label_image (std::terminate in the CLI).
TEST(FuzzRegressionTest, metaimage_with_an_unknown_element_type_is_an_io_error) {
    const auto dir = voxsphere::testing::scratch_dir("fuzz_regression_test");
    const auto path = (dir / "unknown_type.mha").string();
    std::ofstream(path, std::ios::binary)
        << "ObjectType = Image\nNDims = 3\nDimSize = 2 2 2\nElementSpacing = 1 1 1\n"
           "ElementType = MET_UCH\x7f\nElementDataFile = LOCAL\n"
        << std::string(8, '\1');
    try {
        (void)io::read_label_image(path);
        ADD_FAILURE() << "read an image of an unknown element type";
    } catch (const engine::IoError& e) {
        EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    } catch (const engine::InvalidInput& e) {
        EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    }
}

// image_read_fuzz finding 3 (timeout): ITK's MetaIO loops on a huge NDims; refused first.
TEST(FuzzRegressionTest, metaimage_with_a_huge_ndims_is_refused_at_once) {
    const auto dir = voxsphere::testing::scratch_dir("fuzz_regression_test");
    const auto path = (dir / "huge_ndims.mha").string();
    std::ofstream(path, std::ios::binary)
        << "ObjectType = Image\nNDims = 8888888888888888888888888888\nDimSize = 6 6 6\n"
           "ElementSpacing = 1 1 1\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n"
        << std::string(216, '\1');
    try {
        (void)io::read_label_image(path);
        ADD_FAILURE() << "read a MetaImage with NDims 8888888888888888888888888888";
    } catch (const engine::IoError& e) {
        EXPECT_NE(std::string(e.what()).find(path + ": invalid MetaImage NDims"), std::string::npos)
            << e.what();
    }
}

// image_read_fuzz finding 4: a corrupt compressed MetaImage header makes ITK's MetaIO allocate
// 2^63 bytes (MetaImage::M_ReadElements). A normal build gets std::bad_alloc, which reached the
// user as "load: std::bad_alloc"; it is now an IoError naming the file. The finding's bytes (the
// format byte removed) as hex. Under AddressSanitizer the allocation itself aborts: skipped.
TEST(FuzzRegressionTest, metaimage_asking_for_exabytes_is_an_io_error) {
#if defined(__SANITIZE_ADDRESS__)
    GTEST_SKIP() << "ASan aborts on the 2^63-byte allocation inside ITK before it can throw";
#else
    const char* hex =
        "4f626a65638a8a8a8a8a8a8a8a8a8a8a8a8a8a74547970656163696e67203d2031203120310a456c656d656e74547970"
        "65203d204d45545f55434841520a024f626a65637454797065203d20496d6167650a4e44696d73203d20320a44696d53"
        "697a65203d2036203620360a456c656d656e7457706163696e67203d2031203120310a456c656d656e7454797065203d"
        "204d45545f5560434841520a436f6d7072657373656444617461203d205472436f6d7072657373656444617461203d20"
        "547275650a436f6d70726573736554797065203d20496d6167650a4e44696d73203d20330a4469644461746153697a65"
        "2075650a436f6d70726573736554797065203d20496d6167650a4e44696d73203d20330a4469644461746153697a6520"
        "3d2033330a456c656d656e74446174613d20496d6167650a4e44692e6864726d73203d20320a44696d53697a65203d20"
        "36203620360a456c656d656e7457706163696e67203d2031203120310a456c656d656e3d2033330a456c656d656e7444"
        "6174613d20496d6167746146696c65203d204c4f43414c0a789c636046696c65203d204c4f43414c0a789c6360201e30"
        "32820910052121203d20496d6167650a4e44696d73203d20330a44696d53697a65283d2036203620360a456c656d656e"
        "7453706163696e67203d2031203120310a456c656d656e7454797065203d204d45545f55434841520a456c656d656e74"
        "4461746146696c65203d0000000000000000000000000000010101010000010101018a8a8a8a8a8a8a8a8a8a8a8a8a74"
        "54797065203d20496d6167650a4e44696d73203d20330a7454797065203d204d45545f55434841520a436f6d70726573"
        "73656444617461203d20547275650a436f6d70726573736554797065203d20496d6167650a4e44696d73203d20330a44"
        "69644461746153697a65203d2033330a456c656d656e744461746146696c65203d204c4f43414c0a789c636046696c65"
        "203d204c4f43414c0a789c6360201e303182091005212122a84a1044696d53697a65203d2036203620360a456c656d65"
        "6e7453706163696e67203d2031203120310ab2282a4954438c5d780100456c656d656e74547970000000000000000018"
        "940039";
    std::string bytes;
    for (const char* p = hex; p[0] != '\0' && p[1] != '\0'; p += 2)
        bytes.push_back(static_cast<char>(std::stoi(std::string(p, 2), nullptr, 16)));
    const auto dir = voxsphere::testing::scratch_dir("fuzz_regression_test");
    const auto path = (dir / "exabytes.mha").string();
    std::ofstream(path, std::ios::binary) << bytes;
    try {
        (void)io::read_label_image(path);
        ADD_FAILURE() << "read the corrupt MetaImage";
    } catch (const engine::IoError& e) {
        EXPECT_NE(std::string(e.what()).find(path + ": "), std::string::npos) << e.what();
    }
#endif
}
