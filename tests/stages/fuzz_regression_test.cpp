// Replays inputs of the libFuzzer targets (fuzz/) in the normal build: the mask decoder of
// fuzz/mask_decode.h with the property of fuzz/mask_topology_fuzz.cpp (repair gives a ball; the
// surface is a sphere exactly when the voxel object is a ball without surface pinches), on small
// hand-written inputs and on every finding of scripts/fuzz.sh (issue #11), written out as bytes.
#include <gtest/gtest.h>

#include <unistd.h>

#include <chrono>
#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <string>
#include <utility>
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

// image_read_fuzz finding 4: a corrupt compressed MetaImage header made ITK's MetaIO allocate
// 2^63 bytes (MetaImage::M_ReadElements): its ElementDataFile is empty, so MetaIO opened the
// header's folder as the data file, and ext4 reports a folder's size as 2^63 - 1, which MetaIO
// took as the compressed size. A normal build got std::bad_alloc, ASan aborted. The data file
// is now checked (a regular file) before ITK reads. The finding's bytes (the format byte
// removed) as hex.
TEST(FuzzRegressionTest, metaimage_asking_for_exabytes_is_an_io_error) {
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
        EXPECT_NE(std::string(e.what()).find(path + ": MetaImage data file '"), std::string::npos)
            << e.what();
        EXPECT_NE(std::string(e.what()).find("is not a regular file"), std::string::npos)
            << e.what();
    }
}

namespace {

// A compressed MetaImage as write_label_image writes it (CompressedData = True,
// CompressedDataSize = N, ElementDataFile = LOCAL) with `field = value` of its header replaced.
std::string edited_mha(const std::string& name, const std::string& field, const std::string& value) {
    const auto dir = voxsphere::testing::scratch_dir("fuzz_regression_test");
    const auto path = (dir / (name + ".mha")).string();
    engine::LabelImage image;
    image.frame.size = {6, 5, 4};
    image.labels.assign(120, 0);
    for (size_t i = 0; i < image.labels.size(); i += 3) image.labels[i] = 1 + static_cast<int32_t>(i % 5);
    io::write_label_image(image, path);
    std::string bytes;
    {
        std::ifstream in(path, std::ios::binary);
        bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    }
    const auto at = bytes.find("\n" + field + " = ");
    if (at == std::string::npos) {
        ADD_FAILURE() << "write_label_image wrote no " << field << " line";
        return path;
    }
    const auto start = at + 1 + field.size() + 3;
    bytes.replace(start, bytes.find('\n', start) - start, value);
    std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
    return path;
}

std::string io_error_of(const std::string& path) {
    try {
        (void)io::read_label_image(path);
    } catch (const engine::IoError& e) {
        return e.what();
    }
    return "(read without an error)";
}

}  // namespace

// The checks of the MetaImage data before ITK reads it (io/image_io.cpp, check_metaimage_data),
// on generated files: the header's sizes come from MetaIO's own parse of it.
TEST(FuzzRegressionTest, metaimage_data_is_checked_before_itk_reads_it) {
    {  // the file as written reads back (the edits below are the only faults)
        const auto path = edited_mha("unchanged", "ElementDataFile", "LOCAL");
        const auto image = io::read_label_image(path);
        EXPECT_EQ(image.labels.size(), 120u);
        EXPECT_EQ(image.labels[3], 4);
    }
    // The data file is the header's folder: an empty name, ".", or the folder by name.
    for (const std::string name : {"", ".", "./"}) {
        SCOPED_TRACE("ElementDataFile '" + name + "'");
        const auto path = edited_mha("folder_data", "ElementDataFile", name);
        const auto e = io_error_of(path);
        EXPECT_NE(e.find(path + ": MetaImage data file '"), std::string::npos) << e;
        EXPECT_NE(e.find("is not a regular file"), std::string::npos) << e;
    }
    {
        const auto path = edited_mha("missing_data", "ElementDataFile", "nothing_here.zraw");
        const auto e = io_error_of(path);
        EXPECT_NE(e.find("nothing_here.zraw' not found"), std::string::npos) << e;
    }
    // CompressedDataSize beyond the file (MetaIO allocates that many bytes) or negative.
    for (const std::string size : {"1000000000000", "4611686018427387904", "-5", "100000"}) {
        SCOPED_TRACE("CompressedDataSize " + size);
        const auto path = edited_mha("compressed_size", "CompressedDataSize", size);
        const auto e = io_error_of(path);
        EXPECT_NE(e.find(path + ": truncated MetaImage data"), std::string::npos) << e;
    }
    // Data in several files (a slice list, a file-name pattern): refused. image_read_fuzz
    // finding 7: an uncompressed LIST followed by empty lines made MetaIO index a string at
    // length() - 1 = npos (SEGV in MetaImage::ReadStream).
    for (const std::string name : {"LIST", "LIST 2D\n\n\n", "slice_%03d.raw 1 4 1", "%s%s%n"}) {
        SCOPED_TRACE("ElementDataFile '" + name + "'");
        const auto path = edited_mha("several_files", "ElementDataFile", name);
        const auto e = io_error_of(path);
        EXPECT_NE(e.find(path + ": MetaImage data in several files"), std::string::npos) << e;
    }
    {
        const auto dir = voxsphere::testing::scratch_dir("fuzz_regression_test");
        const auto path = (dir / "raw_list.mha").string();
        std::ofstream(path, std::ios::binary)
            << "NDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = LIST\n\n\n";
        const auto e = io_error_of(path);
        EXPECT_NE(e.find(path + ": MetaImage data in several files"), std::string::npos) << e;
    }
}

// image_read_fuzz finding 5 (timeout): a NIfTI header with sform_code 1 and an sform offset of
// -1.7e38 kept ITK's NIfTI reader in vnl_svd for minutes (> 100 s). The header's geometry is
// now checked before ITK reads it. Generated: a NIfTI written by write_label_image, patched.
TEST(FuzzRegressionTest, nifti_with_an_absurd_sform_is_refused_before_itk) {
    const auto dir = voxsphere::testing::scratch_dir("fuzz_regression_test");
    engine::LabelImage image;
    image.frame.size = {6, 6, 6};
    image.labels.assign(216, 1);
    const auto write_patched = [&](const std::string& name, size_t at, float value) {
        const auto path = (dir / (name + ".nii")).string();
        io::write_label_image(image, path);
        std::string b;
        {
            std::ifstream in(path, std::ios::binary);
            b.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
        }
        const int16_t sform_code = 1;
        std::memcpy(b.data() + 254, &sform_code, 2);
        std::memcpy(b.data() + at, &value, 4);
        std::ofstream(path, std::ios::binary | std::ios::trunc) << b;
        return path;
    };
    {  // the patch alone (sform_code 1, a sane offset) reads
        const auto path = write_patched("sane_sform", 280 + 28, 12.5f);
        EXPECT_EQ(io::read_label_image(path).labels.size(), 216u);
    }
    for (const float bad : {-1.7014118e38f, std::numeric_limits<float>::infinity(),
                            std::numeric_limits<float>::quiet_NaN(), 2e9f}) {
        SCOPED_TRACE(bad);
        const auto path = write_patched("absurd_sform", 280 + 28, bad);
        const auto t0 = std::chrono::steady_clock::now();
        const auto e = io_error_of(path);
        EXPECT_NE(e.find(path + ": invalid NIfTI srow value"), std::string::npos) << e;
        EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 5.0);
    }
}

// image_read_fuzz finding 6: a MetaImage header line of 300 characters (a field name ITK's MetaIO
// does not know) overflowed MetaIO's 255-byte field name (strcpy: abort in __strcpy_chk); string
// values (Comment, ObjectType, ...) go into such arrays too. Lines are now limited to 254
// characters before ITK reads the header. Generated.
TEST(FuzzRegressionTest, metaimage_header_lines_longer_than_metaio_arrays_are_refused) {
    const auto dir = voxsphere::testing::scratch_dir("fuzz_regression_test");
    const std::string tail =
        "NDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n" +
        std::string(8, '\1');
    const std::vector<std::pair<std::string, std::string>> headers = {
        {"long_name", "ObjectType0" + std::string(300, '\xe6') + "\n"},
        {"long_comment", "Comment = " + std::string(290, 'c') + "\n"},
        {"long_name_cr", "ObjectType = Image\r" + std::string(260, 'k') + " = 1\n"},
    };
    for (const auto& [name, head] : headers) {
        SCOPED_TRACE(name);
        const auto path = (dir / (name + ".mha")).string();
        std::ofstream(path, std::ios::binary) << head << tail;
        const auto e = io_error_of(path);
        EXPECT_NE(e.find(path + ": MetaImage header line "), std::string::npos) << e;
        EXPECT_NE(e.find("characters (at most 254)"), std::string::npos) << e;
    }
    // A comment of 254 characters is read.
    const auto path = (dir / "comment_254.mha").string();
    std::ofstream(path, std::ios::binary) << "Comment = " << std::string(244, 'c') << "\n" << tail;
    EXPECT_EQ(io::read_label_image(path).labels.size(), 8u);
}

// image_read_fuzz finding 8 (timeout): "NDims\0=55000000000006" is NDims to MetaIO, which
// compares field names as C strings; MetaIO also reads the number as a double ("1e9"). Generated.
TEST(FuzzRegressionTest, metaimage_ndims_is_read_as_metaio_reads_it) {
    const auto dir = voxsphere::testing::scratch_dir("fuzz_regression_test");
    for (const std::string& ndims : {std::string("NDims\0=55000000000006", 22), std::string("NDims = 1e9"),
                                    std::string("NDims: 88888888"), std::string(" NDims\t= 17")}) {
        SCOPED_TRACE(ndims);
        const auto path = (dir / "ndims_variant.mha").string();
        std::ofstream(path, std::ios::binary | std::ios::trunc)
            << ndims << "\nDimSize = 6 6 6\nElementSpacing = 1 1 1\nElementType = MET_UCHAR\n"
            << "ElementDataFile = LOCAL\n" << std::string(216, '\1');
        const auto t0 = std::chrono::steady_clock::now();
        const auto e = io_error_of(path);
        EXPECT_NE(e.find(path + ": invalid MetaImage NDims"), std::string::npos) << e;
        EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 5.0);
    }
}
