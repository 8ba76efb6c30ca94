#include "io/image_io.h"

#include <gtest/gtest.h>

#include "tests/helpers.h"
#include <unistd.h>
#include <zlib.h>
#if __has_include(<hdf5.h>)
#include <hdf5.h>
#else
#include <hdf5/serial/hdf5.h>
#endif

#include <array>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "engine/errors.h"

namespace fs = std::filesystem;
using voxsphere::engine::InvalidInput;
using voxsphere::engine::IoError;
using voxsphere::engine::LabelImage;
using voxsphere::io::ReadOptions;
using voxsphere::io::read_label_image;
using voxsphere::io::write_label_image;

namespace {

const fs::path kData = VOXSPHERE_SHARED_DATA;

fs::path temp_dir() { return voxsphere::testing::scratch_dir("image_io_test"); }

// Rotation Rz(30°)·Rx(20°), row-major.
std::array<double, 9> rotated_direction() {
    const double a = 30.0 * M_PI / 180.0, b = 20.0 * M_PI / 180.0;
    const double ca = std::cos(a), sa = std::sin(a), cb = std::cos(b), sb = std::sin(b);
    // Rz = [ca -sa 0; sa ca 0; 0 0 1], Rx = [1 0 0; 0 cb -sb; 0 sb cb]
    return {ca, -sa * cb, sa * sb, sa, ca * cb, -ca * sb, 0, sb, cb};
}

LabelImage make_image(int32_t lo, int32_t hi, uint32_t seed = 42) {
    LabelImage img;
    img.frame.size = {7, 5, 4};
    img.frame.spacing = {0.7, 1.2, 2.5};
    img.frame.origin = {-10.5, 3.25, 7.0};
    img.frame.direction = rotated_direction();
    std::mt19937 rng(seed);
    std::uniform_int_distribution<int32_t> dist(lo, hi);
    img.labels.resize(static_cast<size_t>(img.frame.voxel_count()));
    for (auto& v : img.labels) v = dist(rng);
    img.labels[0] = lo;
    img.labels[1] = hi;
    return img;
}

void expect_same(const LabelImage& a, const LabelImage& b, double direction_tol) {
    EXPECT_EQ(a.frame.size, b.frame.size);
    for (size_t k = 0; k < 3; ++k) {
        EXPECT_NEAR(a.frame.spacing[k], b.frame.spacing[k], 1e-6 * a.frame.spacing[k]) << k;
        EXPECT_NEAR(a.frame.origin[k], b.frame.origin[k], 1e-5) << k;
    }
    for (size_t k = 0; k < 9; ++k) {
        EXPECT_NEAR(a.frame.direction[k], b.frame.direction[k], direction_tol) << k;
    }
    EXPECT_EQ(a.labels, b.labels);
}

void write_bytes(const fs::path& p, const std::string& bytes) {
    std::ofstream out(p, std::ios::binary);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

std::string read_bytes(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// MetaImage with inline data: the easiest way to make files that ITK would refuse to write.
fs::path write_mha(const std::string& name, const std::string& header_lines,
                   const std::string& data) {
    const fs::path p = temp_dir() / name;
    write_bytes(p, "ObjectType = Image\n" + header_lines +
                       "BinaryData = True\nBinaryDataByteOrderMSB = False\n"
                       "ElementDataFile = LOCAL\n" +
                       data);
    return p;
}

template <typename T>
std::string raw(const std::vector<T>& v) {
    return {reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T)};
}

// Checks that f throws E with a message that contains the path and `fragment`.
template <typename E>
void expect_error(const std::function<void()>& f, const std::string& path,
                  const std::string& fragment) {
    try {
        f();
        ADD_FAILURE() << "no exception for " << path;
    } catch (const E& e) {
        const std::string m = e.what();
        EXPECT_NE(m.find(path), std::string::npos) << m;
        EXPECT_NE(m.find(fragment), std::string::npos) << m;
        EXPECT_EQ(m.find('\n'), std::string::npos) << "multi-line message: " << m;
    } catch (const std::exception& e) {
        ADD_FAILURE() << "wrong exception type for " << path << ": " << e.what();
    }
}

std::map<int32_t, int64_t> histogram(const LabelImage& img) {
    std::map<int32_t, int64_t> h;
    for (const int32_t v : img.labels) ++h[v];
    return h;
}

#define SKIP_IF_MISSING(p)                                                            \
    if (!fs::exists(p)) GTEST_SKIP() << "shared data not available: " << (p).string()

double seconds_since(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// --- MGH writer for tests (big-endian, 284-byte header) -------------------------------------
void put32(std::string& s, size_t at, uint32_t v) {
    for (int k = 0; k < 4; ++k) s[at + static_cast<size_t>(k)] = static_cast<char>(v >> (24 - 8 * k));
}
std::string mgh_bytes(std::array<int32_t, 3> dims, int32_t type, const std::array<float, 3>& sp,
                      const std::array<float, 9>& mdc, const std::array<float, 3>& c_ras,
                      const std::vector<int32_t>& values) {
    std::string s(284, '\0');
    put32(s, 0, 1);
    for (size_t k = 0; k < 3; ++k) put32(s, 4 + 4 * k, static_cast<uint32_t>(dims[k]));
    put32(s, 16, 1);
    put32(s, 20, static_cast<uint32_t>(type));
    s[28] = 0;
    s[29] = 1;  // goodRASflag
    for (size_t k = 0; k < 3; ++k) put32(s, 30 + 4 * k, std::bit_cast<uint32_t>(sp[k]));
    for (size_t k = 0; k < 9; ++k) put32(s, 42 + 4 * k, std::bit_cast<uint32_t>(mdc[k]));
    for (size_t k = 0; k < 3; ++k) put32(s, 78 + 4 * k, std::bit_cast<uint32_t>(c_ras[k]));
    for (const int32_t v : values) {
        if (type == 0) {
            s.push_back(static_cast<char>(v));
        } else if (type == 4) {
            s.push_back(static_cast<char>(v >> 8));
            s.push_back(static_cast<char>(v));
        } else {
            const uint32_t u = type == 3 ? std::bit_cast<uint32_t>(static_cast<float>(v))
                                         : static_cast<uint32_t>(v);
            std::string w(4, '\0');
            put32(w, 0, u);
            s += w;
        }
    }
    return s;
}

void write_gz(const fs::path& p, const std::string& bytes) {
    gzFile f = gzopen(p.c_str(), "wb");
    ASSERT_NE(f, nullptr);
    ASSERT_EQ(gzwrite(f, bytes.data(), static_cast<unsigned>(bytes.size())),
              static_cast<int>(bytes.size()));
    gzclose(f);
}

}  // namespace

// --- round trips ------------------------------------------------------------------------------

TEST(ImageIoTest, round_trip_keeps_labels_and_frame_in_every_writable_format) {
    const LabelImage img = make_image(0, 9);
    for (const char* name : {"rt.nii", "rt.nii.gz", "rt.nrrd", "rt.nhdr", "rt.mha", "rt.mhd"}) {
        SCOPED_TRACE(name);
        const std::string p = (temp_dir() / name).string();
        write_label_image(img, p);
        const LabelImage back = read_label_image(p);
        // NIfTI stores the rotation as a float quaternion.
        const bool nifti = std::string(name).find(".nii") != std::string::npos;
        expect_same(img, back, nifti ? 1e-6 : 1e-12);
        EXPECT_EQ(back.source, p);
    }
}

TEST(ImageIoTest, round_trip_chooses_a_type_that_holds_the_values) {
    // int16 range (negative values) and int32 range (beyond int16).
    for (const auto& [lo, hi] : {std::pair{-300, 1000}, std::pair{-5, 70000}}) {
        const LabelImage img = make_image(lo, hi, 7);
        for (const char* name : {"wide.nrrd", "wide.nii.gz", "wide.mha"}) {
            SCOPED_TRACE(std::string(name) + " " + std::to_string(hi));
            const std::string p = (temp_dir() / name).string();
            write_label_image(img, p);
            expect_same(img, read_label_image(p), 1e-6);
        }
    }
    // The smallest type is used: uint8 data makes the smallest raw file.
    const LabelImage small = make_image(0, 255, 3);
    const LabelImage mid = make_image(0, 256, 3);
    const std::string a = (temp_dir() / "u8.mhd").string(), b = (temp_dir() / "i16.mhd").string();
    write_label_image(small, a);
    write_label_image(mid, b);
    EXPECT_NE(read_bytes(a).find("MET_UCHAR"), std::string::npos);
    EXPECT_NE(read_bytes(b).find("MET_SHORT"), std::string::npos);
}

TEST(ImageIoTest, single_slice_volume_is_three_dimensional) {
    LabelImage img = make_image(0, 3);
    img.frame.size = {7, 5, 1};
    img.labels.resize(35);
    for (const char* name : {"slice.nii", "slice.nrrd", "slice.mha"}) {
        SCOPED_TRACE(name);
        const std::string p = (temp_dir() / name).string();
        write_label_image(img, p);
        const LabelImage back = read_label_image(p);
        EXPECT_EQ(back.frame.size, (std::array<int64_t, 3>{7, 5, 1}));
        EXPECT_EQ(back.labels, img.labels);
    }
}

TEST(ImageIoTest, file_stem_strips_only_image_extensions) {
    using voxsphere::io::file_stem;
    EXPECT_EQ(file_stem("/a/b/case01.nii.gz"), "case01");
    EXPECT_EQ(file_stem("x.nrrd"), "x");
    EXPECT_EQ(file_stem("dir.d/a.b.mha"), "a.b");
    EXPECT_EQ(file_stem("scan.NII.GZ"), "scan");
    EXPECT_EQ(file_stem("aparc.a2009s+aseg.mgz"), "aparc.a2009s+aseg");
    EXPECT_EQ(file_stem("stack.tiff"), "stack");
    EXPECT_EQ(file_stem("brain.mnc"), "brain");
}

TEST(ImageIoTest, float_image_with_integer_values_is_accepted) {
    std::vector<float> v(24);
    for (size_t i = 0; i < v.size(); ++i) v[i] = static_cast<float>(i % 5) - 1.0f;
    const auto p = write_mha("intfloat.mha",
                             "NDims = 3\nDimSize = 4 3 2\nElementSpacing = 0.5 1 2\n"
                             "ElementType = MET_FLOAT\n",
                             raw(v));
    const LabelImage img = read_label_image(p.string());
    ASSERT_EQ(img.labels.size(), 24u);
    EXPECT_EQ(img.labels[7], 1);  // 7 % 5 − 1
    EXPECT_EQ(img.labels[5], -1);
    EXPECT_DOUBLE_EQ(img.frame.spacing[2], 2.0);
}

// --- bad inputs -------------------------------------------------------------------------------

TEST(ImageIoTest, missing_file_is_io_error) {
    const std::string p = (temp_dir() / "nope.nii.gz").string();
    expect_error<IoError>([&] { (void)read_label_image(p); }, p, "no such file");
}

TEST(ImageIoTest, unknown_extension_is_io_error) {
    const auto p = temp_dir() / "labels.xyz";
    write_bytes(p, "hello");
    expect_error<IoError>([&] { (void)read_label_image(p.string()); }, p.string(),
                          "unsupported or unrecognized image format");
}

TEST(ImageIoTest, text_file_with_image_extension_is_io_error) {
    for (const char* name : {"text.nii", "text.nii.gz", "text.nrrd", "text.mha", "text.tif",
                             "text.mgz", "text.mnc"}) {
        const auto p = temp_dir() / name;
        write_bytes(p, "this is not an image, just some text that is long enough to look at\n"
                       "and a second line of it, to fill a few hundred bytes of header space."
                       "0123456789012345678901234567890123456789012345678901234567890123456789"
                       "0123456789012345678901234567890123456789012345678901234567890123456789");
        expect_error<IoError>([&] { (void)read_label_image(p.string()); }, p.string(), "");
    }
}

TEST(ImageIoTest, truncated_files_are_io_errors) {
    LabelImage img = make_image(0, 200, 11);
    img.frame.size = {40, 40, 40};
    img.labels.resize(64000);
    std::mt19937 rng(5);
    for (auto& v : img.labels) v = static_cast<int32_t>(rng() % 200);
    for (const char* name : {"big.nii.gz", "big.nii", "big.nrrd", "big.mha"}) {
        SCOPED_TRACE(name);
        const auto full = temp_dir() / name;
        write_label_image(img, full.string());
        const std::string bytes = read_bytes(full);
        const auto cut = temp_dir() / (std::string("cut_") + name);
        write_bytes(cut, bytes.substr(0, bytes.size() / 2));
        expect_error<IoError>([&] { (void)read_label_image(cut.string()); }, cut.string(), "");
    }
}

TEST(ImageIoTest, float_image_with_fractional_value_is_invalid_input) {
    std::vector<float> v(24, 1.0f);
    v[1 + 4 * (2 + 3 * 1)] = 0.5f;  // voxel (1,2,1)
    const auto p = write_mha("half.mha", "NDims = 3\nDimSize = 4 3 2\nElementType = MET_FLOAT\n",
                             raw(v));
    expect_error<InvalidInput>([&] { (void)read_label_image(p.string()); }, p.string(),
                               "float image has non-integer value 0.5 at voxel (1,2,1); not a "
                               "label image");
}

TEST(ImageIoTest, float_image_with_nan_is_invalid_input) {
    std::vector<double> v(24, 2.0);
    v[5] = std::nan("");
    const auto p = write_mha("nan.mha", "NDims = 3\nDimSize = 4 3 2\nElementType = MET_DOUBLE\n",
                             raw(v));
    expect_error<InvalidInput>([&] { (void)read_label_image(p.string()); }, p.string(),
                               "non-integer value nan at voxel (1,1,0)");
}

TEST(ImageIoTest, values_outside_int32_are_invalid_input) {
    std::vector<uint32_t> v(24, 3u);
    v[2] = 3'000'000'000u;
    const auto p = write_mha("u32.mha", "NDims = 3\nDimSize = 4 3 2\nElementType = MET_UINT\n",
                             raw(v));
    expect_error<InvalidInput>([&] { (void)read_label_image(p.string()); }, p.string(),
                               "outside the int32 label range");
    std::vector<double> d(24, 3.0);
    d[3] = 1e10;
    const auto q = write_mha("d.mha", "NDims = 3\nDimSize = 4 3 2\nElementType = MET_DOUBLE\n",
                             raw(d));
    expect_error<InvalidInput>([&] { (void)read_label_image(q.string()); }, q.string(),
                               "outside the int32 label range");
}

TEST(ImageIoTest, two_dimensional_image_is_invalid_input) {
    const auto p = write_mha("flat.mha", "NDims = 2\nDimSize = 4 3\nElementType = MET_UCHAR\n",
                             std::string(12, '\1'));
    expect_error<InvalidInput>([&] { (void)read_label_image(p.string()); }, p.string(), "2D");
}

TEST(ImageIoTest, four_dimensional_image_with_time_points_is_invalid_input) {
    const auto p = write_mha("time.mha", "NDims = 4\nDimSize = 4 3 2 3\nElementType = MET_UCHAR\n",
                             std::string(72, '\1'));
    expect_error<InvalidInput>([&] { (void)read_label_image(p.string()); }, p.string(),
                               "4D image with 3 time points");
    // A single time point is a 3D image.
    std::string one(24, '\0');
    one[23] = 4;
    const auto q = write_mha("time1.mha", "NDims = 4\nDimSize = 4 3 2 1\nElementType = MET_UCHAR\n",
                             one);
    const LabelImage img = read_label_image(q.string());
    EXPECT_EQ(img.frame.size, (std::array<int64_t, 3>{4, 3, 2}));
    EXPECT_EQ(img.labels[23], 4);
}

TEST(ImageIoTest, rgb_pixels_are_invalid_input) {
    const auto p = write_mha("rgb.mha",
                             "NDims = 3\nDimSize = 4 3 2\nElementNumberOfChannels = 3\n"
                             "ElementType = MET_UCHAR\n",
                             std::string(72, '\1'));
    expect_error<InvalidInput>([&] { (void)read_label_image(p.string()); }, p.string(),
                               "3 components");
}

TEST(ImageIoTest, zero_and_negative_spacing_are_invalid_input) {
    int i = 0;
    for (const char* sp : {"0 1 1", "1 -2 1", "1 1 0"}) {
        SCOPED_TRACE(sp);
        const auto p = write_mha("sp" + std::to_string(i++) + ".mha",
                                 std::string("NDims = 3\nDimSize = 4 3 2\nElementSpacing = ") +
                                     sp + "\nElementType = MET_UCHAR\n",
                                 std::string(24, '\1'));
        expect_error<InvalidInput>([&] { (void)read_label_image(p.string()); }, p.string(),
                                   "invalid voxel spacing");
    }
}

// MetaIO cannot parse "nan" or "inf", so NaN/inf spacing is tested with a hand-made NIfTI-1
// header (pixdim), which ITK passes through.
TEST(ImageIoTest, nan_and_inf_spacing_in_nifti_are_invalid_input) {
    for (const float bad : {std::nanf(""), INFINITY, 0.0f}) {
        std::string h(352, '\0');
        auto put_i16 = [&](size_t at, int16_t v) { std::memcpy(&h[at], &v, 2); };
        auto put_f32 = [&](size_t at, float v) { std::memcpy(&h[at], &v, 4); };
        const int32_t sizeof_hdr = 348;
        std::memcpy(&h[0], &sizeof_hdr, 4);
        const std::array<int16_t, 8> dim{3, 4, 3, 2, 1, 1, 1, 1};
        for (size_t k = 0; k < 8; ++k) put_i16(40 + 2 * k, dim[k]);
        put_i16(70, 2);  // DT_UNSIGNED_CHAR
        put_i16(72, 8);  // bitpix
        const std::array<float, 8> pixdim{1, 1, bad, 1, 1, 1, 1, 1};
        for (size_t k = 0; k < 8; ++k) put_f32(76 + 4 * k, pixdim[k]);
        put_f32(108, 352.0f);  // vox_offset
        std::memcpy(&h[344], "n+1", 4);
        const auto p = temp_dir() / (std::isnan(bad) ? "nan.nii" : bad == 0 ? "zero.nii" : "inf.nii");
        write_bytes(p, h + std::string(24, '\1'));
        SCOPED_TRACE(p.string());
        expect_error<InvalidInput>([&] { (void)read_label_image(p.string()); }, p.string(),
                                   "invalid voxel spacing");
    }
}

TEST(ImageIoTest, too_many_voxels_is_invalid_input_before_reading) {
    const LabelImage img = make_image(0, 3);
    const std::string p = (temp_dir() / "limit.nrrd").string();
    write_label_image(img, p);
    ReadOptions opt;
    opt.max_voxels = 139;
    expect_error<InvalidInput>([&] { (void)read_label_image(p, opt); }, p, "exceeds the limit");
    opt.max_voxels = 140;
    EXPECT_EQ(read_label_image(p, opt).labels.size(), 140u);
    // The limit is checked from the header alone: a header announcing 10^12 voxels with no
    // data behind it is refused as too large, not as truncated.
    const auto h = write_mha("huge.mha",
                             "NDims = 3\nDimSize = 10000 10000 10000\nElementType = MET_UCHAR\n",
                             "");
    opt.max_voxels = 1'000'000'000;
    expect_error<InvalidInput>([&] { (void)read_label_image(h.string(), opt); }, h.string(),
                               "exceeds the limit");
}

TEST(ImageIoTest, unwritable_destination_is_io_error) {
    const LabelImage img = make_image(0, 3);
    const std::string p = (temp_dir() / "no_such_dir" / "x.nii.gz").string();
    expect_error<IoError>([&] { write_label_image(img, p); }, p, "");
    const std::string q = (temp_dir() / "x.png").string();
    expect_error<IoError>([&] { write_label_image(img, q); }, q, "cannot write this format");
}

// --- FreeSurfer MGH ---------------------------------------------------------------------------

TEST(ImageIoTest, mgh_header_gives_freesurfer_vox2ras_in_lps) {
    // 4x3x2 voxels, spacing (1,2,3), Mdc = FreeSurfer's coronal default, c_ras = (10, 20, 30).
    const std::array<float, 9> mdc{-1, 0, 0, 0, 0, -1, 0, 1, 0};
    std::vector<int32_t> values(24);
    for (size_t i = 0; i < 24; ++i) values[i] = static_cast<int32_t>(i);
    for (int type : {0, 1, 3, 4}) {
        SCOPED_TRACE(type);
        const std::string bytes = mgh_bytes({4, 3, 2}, type, {1, 2, 3}, mdc, {10, 20, 30}, values);
        std::string stem = std::to_string(type);
        stem.insert(stem.begin(), 't');
        const auto p = temp_dir() / (stem + ".mgz");
        write_gz(p, bytes);
        const auto q = temp_dir() / (stem + ".mgh");
        write_bytes(q, bytes);
        for (const auto& path : {p, q}) {
            const LabelImage img = read_label_image(path.string());
            EXPECT_EQ(img.frame.size, (std::array<int64_t, 3>{4, 3, 2}));
            EXPECT_EQ(img.labels, values);
            EXPECT_EQ(img.frame.spacing, (std::array<double, 3>{1, 2, 3}));
            // RAS: axes x → (−1,0,0), y → (0,0,−1), z → (0,1,0); D·size/2 = (2, 3, 3);
            // P0 = c_ras − Mdc·D·size/2 = (10,20,30) − (−2, 3, −3) = (12, 17, 33);
            // LPS negates the x and y rows.
            EXPECT_NEAR(img.frame.origin[0], -12.0, 1e-9);
            EXPECT_NEAR(img.frame.origin[1], -17.0, 1e-9);
            EXPECT_NEAR(img.frame.origin[2], 33.0, 1e-9);
            const std::array<double, 9> lps{1, 0, 0, 0, 0, -1, 0, -1, 0};
            EXPECT_EQ(img.frame.direction, lps);
        }
    }
}

TEST(ImageIoTest, truncated_or_multiframe_mgh_is_refused) {
    const std::array<float, 9> mdc{1, 0, 0, 0, 1, 0, 0, 0, 1};
    std::vector<int32_t> values(1000, 7);
    std::string bytes = mgh_bytes({10, 10, 10}, 1, {1, 1, 1}, mdc, {0, 0, 0}, values);
    const auto p = temp_dir() / "cut.mgz";
    write_gz(p, bytes.substr(0, bytes.size() - 100));
    expect_error<IoError>([&] { (void)read_label_image(p.string()); }, p.string(), "truncated");
    // gzip stream cut in half.
    const auto full = temp_dir() / "full.mgz";
    write_gz(full, bytes);
    const std::string gz = read_bytes(full);
    const auto half = temp_dir() / "half.mgz";
    write_bytes(half, gz.substr(0, gz.size() / 2));
    expect_error<IoError>([&] { (void)read_label_image(half.string()); }, half.string(), "");
    // 3 frames.
    std::string frames = bytes;
    put32(frames, 16, 3);
    const auto f = temp_dir() / "frames.mgh";
    write_bytes(f, frames);
    expect_error<InvalidInput>([&] { (void)read_label_image(f.string()); }, f.string(),
                               "3 frames");
    // Fractional float.
    std::string fl = mgh_bytes({2, 2, 2}, 3, {1, 1, 1}, mdc, {0, 0, 0}, std::vector<int32_t>(8, 1));
    put32(fl, 284 + 4 * 3, std::bit_cast<uint32_t>(0.5f));
    const auto g = temp_dir() / "half.mgh";
    write_bytes(g, fl);
    expect_error<InvalidInput>([&] { (void)read_label_image(g.string()); }, g.string(),
                               "non-integer value 0.5 at voxel (1,1,0)");
}

// --- real data --------------------------------------------------------------------------------

TEST(ImageIoTest, real_nifti_hippocampus) {
    const fs::path p = kData / "niivue-demo-images/hippo.nii.gz";
    SKIP_IF_MISSING(p);
    const LabelImage img = read_label_image(p.string());
    EXPECT_EQ(img.frame.size, (std::array<int64_t, 3>{91, 109, 91}));
    EXPECT_EQ(img.frame.spacing, (std::array<double, 3>{2, 2, 2}));
    const auto h = histogram(img);
    ASSERT_EQ(h.size(), 2u);
    EXPECT_EQ(h.at(9), 522);  // STATS.tsv
}

TEST(ImageIoTest, real_nrrd_spharm_input) {
    const fs::path p = kData / "spharm-pdm-testing/InputImageTestForGen.nrrd";
    SKIP_IF_MISSING(p);
    const LabelImage img = read_label_image(p.string());
    EXPECT_EQ(img.frame.size, (std::array<int64_t, 3>{140, 107, 124}));
    const auto h = histogram(img);
    EXPECT_EQ(img.frame.voxel_count() - h.at(0), 65264);  // STATS.tsv / SOURCES.md
}

namespace {

// A MINC2 file of float voxels stored with x slowest (dimorder xspace,zspace,yspace; HDF5 shape
// nx × nz × ny), voxel (x, y, z) = value(x, y, z); no dimension variables (MINC's defaults).
void write_minc_x_slowest(const std::string& path, std::array<hsize_t, 3> n,
                          const std::function<float(hsize_t, hsize_t, hsize_t)>& value) {
    const hsize_t nx = n[0], ny = n[1], nz = n[2];
    std::vector<float> data(static_cast<size_t>(nx * ny * nz));
    for (hsize_t x = 0; x < nx; ++x)
        for (hsize_t z = 0; z < nz; ++z)
            for (hsize_t y = 0; y < ny; ++y)
                data[static_cast<size_t>((x * nz + z) * ny + y)] = value(x, y, z);
    const hid_t f = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    ASSERT_GE(f, 0);
    for (const char* g : {"/minc-2.0", "/minc-2.0/image", "/minc-2.0/image/0"})
        H5Gclose(H5Gcreate2(f, g, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT));
    const hsize_t dims[3] = {nx, nz, ny};
    const hid_t space = H5Screate_simple(3, dims, nullptr);
    const hid_t ds = H5Dcreate2(f, "/minc-2.0/image/0/image", H5T_NATIVE_FLOAT, space,
                                H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    ASSERT_GE(ds, 0);
    ASSERT_GE(H5Dwrite(ds, H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data()), 0);
    const std::string order = "xspace,zspace,yspace";
    const hid_t type = H5Tcopy(H5T_C_S1);
    H5Tset_size(type, order.size() + 1);
    const hid_t scalar = H5Screate(H5S_SCALAR);
    const hid_t attr = H5Acreate2(ds, "dimorder", type, scalar, H5P_DEFAULT, H5P_DEFAULT);
    H5Awrite(attr, type, order.c_str());
    H5Aclose(attr);
    H5Sclose(scalar);
    H5Tclose(type);
    H5Dclose(ds);
    H5Sclose(space);
    H5Fclose(f);
}

}  // namespace

// MINC data is read in slabs of the file's slowest axis (here x: 40 planes of 512 × 512 floats,
// 1 MiB each, read 16 planes at a time) straight into the labels: every voxel lands at its
// x, y, z place, and of two non-integer voxels the one named is the first in x, y, z order
// (as a conversion of the whole volume names it), though its slab is read last.
TEST(ImageIoTest, minc_read_by_slabs_transposes_and_names_the_first_bad_voxel) {
    const std::string path = (temp_dir() / "x_slowest.mnc").string();
    const std::array<hsize_t, 3> n{40, 512, 512};
    auto label = [](hsize_t x, hsize_t y, hsize_t z) {
        return static_cast<float>((x + 3 * y + 7 * z) % 50);
    };
    write_minc_x_slowest(path, n, label);
    LabelImage img = read_label_image(path);
    ASSERT_EQ(img.frame.size, (std::array<int64_t, 3>{40, 512, 512}));
    int64_t wrong = 0;
    for (hsize_t z = 0; z < n[2]; ++z)
        for (hsize_t y = 0; y < n[1]; ++y)
            for (hsize_t x = 0; x < n[0]; ++x) {
                const auto i = static_cast<size_t>(img.frame.linear(static_cast<int64_t>(x),
                                                                    static_cast<int64_t>(y),
                                                                    static_cast<int64_t>(z)));
                wrong += img.labels[i] != static_cast<int32_t>(label(x, y, z)) ? 1 : 0;
            }
    EXPECT_EQ(wrong, 0);
    img = {};

    write_minc_x_slowest(path, n, [&](hsize_t x, hsize_t y, hsize_t z) {
        if (x == 39 && y == 0 && z == 0) return 0.5f;  // linear index 39: slab 3 of 3
        if (x == 0 && y == 5 && z == 5) return 0.25f;  // linear index 102600: slab 1
        return label(x, y, z);
    });
    try {
        (void)read_label_image(path);
        FAIL() << "no error";
    } catch (const InvalidInput& e) {
        EXPECT_EQ(std::string(e.what()),
                  path + ": float image has non-integer value 0.5 at voxel (39,0,0); not a "
                         "label image");
    }
}

TEST(ImageIoTest, real_minc_colin27_and_cobralab_atlas) {
    const fs::path colin = kData / "cobralab-atlases/colin27-subcortical_labels_striatum-subdivisions.mnc";
    SKIP_IF_MISSING(colin);
    LabelImage img = read_label_image(colin.string());
    EXPECT_EQ(img.frame.size, (std::array<int64_t, 3>{181, 217, 181}));
    auto h = histogram(img);
    EXPECT_EQ(h.at(100), 1523);  // STATS.tsv
    EXPECT_EQ(h.at(115), 4353);
    EXPECT_NEAR(img.frame.spacing[0], 1.0, 1e-12);
    // MINC start (−90, −126, −72) in RAS is (90, 126, −72) in LPS.
    EXPECT_NEAR(img.frame.origin[0], 90.0, 1e-9);
    EXPECT_NEAR(img.frame.origin[1], 126.0, 1e-9);
    EXPECT_NEAR(img.frame.origin[2], -72.0, 1e-9);

    const fs::path atlas = kData / "cobralab-atlases/5-atlas-subcortical_labels_brain1_labels.mnc";
    SKIP_IF_MISSING(atlas);
    const auto t0 = std::chrono::steady_clock::now();
    img = read_label_image(atlas.string());
    std::printf("read %s: %.2f s\n", atlas.filename().c_str(), seconds_since(t0));
    // dimorder xspace,yspace,zspace: HDF5 shape 489x734x503 = x, y, z lengths.
    EXPECT_EQ(img.frame.size, (std::array<int64_t, 3>{489, 734, 503}));
    for (size_t k = 0; k < 3; ++k) EXPECT_NEAR(img.frame.spacing[k], 0.3, 1e-12);
    h = histogram(img);
    EXPECT_EQ(h.size(), 7u);
    EXPECT_EQ(h.at(1), 336277);  // STATS.tsv
    EXPECT_EQ(h.at(2), 53900);
    EXPECT_EQ(h.at(6), 201671);
}

TEST(ImageIoTest, real_mgz_aparc_aseg) {
    const fs::path p = kData / "niivue-demo-images/aparc.a2009s+aseg.mgz";
    SKIP_IF_MISSING(p);
    const auto t0 = std::chrono::steady_clock::now();
    const LabelImage img = read_label_image(p.string());
    std::printf("read %s: %.2f s\n", p.filename().c_str(), seconds_since(t0));
    EXPECT_EQ(img.frame.size, (std::array<int64_t, 3>{256, 256, 256}));
    EXPECT_EQ(img.frame.spacing, (std::array<double, 3>{1, 1, 1}));
    const auto h = histogram(img);
    EXPECT_EQ(h.at(17), 3800);  // left hippocampus, STATS.tsv
    EXPECT_EQ(h.at(53), 3904);  // right hippocampus
    EXPECT_EQ(h.at(2), 222118);
    EXPECT_NEAR(img.frame.direction_determinant(), -1.0, 1e-6);  // conformed LIA: det −1
    // A voxel of the left hippocampus lies at positive LPS x (patient left).
    int64_t i17 = 0;
    while (img.labels[static_cast<size_t>(i17)] != 17) ++i17;
    const auto& f = img.frame;
    const auto p17 = f.to_physical(static_cast<double>(i17 % 256),
                                   static_cast<double>((i17 / 256) % 256),
                                   static_cast<double>(i17 / 65536));
    EXPECT_GT(p17[0], 0.0);
}

TEST(ImageIoTest, real_tiff_stacks) {
    const fs::path p = kData / "bioimage-notebooks-platynereis/"
                               "Platynereis_tp7_channel1_rescaled_256x256x103_gt.tif";
    SKIP_IF_MISSING(p);
    LabelImage img = read_label_image(p.string());
    EXPECT_EQ(img.frame.size, (std::array<int64_t, 3>{256, 256, 103}));
    EXPECT_EQ(img.frame.spacing, (std::array<double, 3>{1, 1, 1}));
    auto h = histogram(img);
    EXPECT_EQ(h.size(), 37u);  // background + 36 nuclei
    EXPECT_EQ(h.at(1), 3374);  // STATS.tsv
    EXPECT_EQ(h.at(3), 9351);

    const fs::path bat = kData / "morpholibj-bat-cochlea/bat-cochlea-volume.tif";
    SKIP_IF_MISSING(bat);
    img = read_label_image(bat.string());
    EXPECT_EQ(img.frame.voxel_count(), 114 * 154 * 121);
    EXPECT_EQ(img.frame.size[2], 114);  // slices (STATS.tsv lists ZYX)
    h = histogram(img);
    EXPECT_EQ(h.at(255), 96650);
    const fs::path sub = kData / "morpholibj-bat-cochlea/bat-cochlea_sub25.tif";
    img = read_label_image(sub.string());
    EXPECT_EQ(img.frame.voxel_count(), 29 * 39 * 30);
    EXPECT_EQ(histogram(img).at(255), 1578);
}

// Reads every .mnc in the shared data and compares every label count with STATS.tsv. Slow
// (~40 volumes of up to 260 M voxels), so it runs only with VOXSPHERE_ALL_MINC=1.
TEST(ImageIoTest, all_minc_files_match_stats) {
    if (std::getenv("VOXSPHERE_ALL_MINC") == nullptr) {
        GTEST_SKIP() << "set VOXSPHERE_ALL_MINC=1 to read every .mnc file";
    }
    const fs::path stats = kData / "STATS.tsv";
    SKIP_IF_MISSING(stats);
    std::map<std::string, std::map<int32_t, int64_t>> expected;
    std::ifstream in(stats);
    std::string line;
    std::getline(in, line);
    while (std::getline(in, line)) {
        std::istringstream ls(line);
        std::string file, shape, spacing, label, nvox;
        std::getline(ls, file, '\t');
        std::getline(ls, shape, '\t');
        std::getline(ls, spacing, '\t');
        std::getline(ls, label, '\t');
        std::getline(ls, nvox, '\t');
        if (file.size() > 4 && file.substr(file.size() - 4) == ".mnc") {
            expected[file][std::stoi(label)] = std::stoll(nvox);
        }
    }
    ASSERT_FALSE(expected.empty());
    for (const auto& [file, counts] : expected) {
        const auto t0 = std::chrono::steady_clock::now();
        const LabelImage img = read_label_image((kData / file).string());
        const auto h = histogram(img);
        std::printf("%-75s %4lldx%4lldx%4lld %.2f s\n", file.c_str(),
                    static_cast<long long>(img.frame.size[0]),
                    static_cast<long long>(img.frame.size[1]),
                    static_cast<long long>(img.frame.size[2]), seconds_since(t0));
        std::fflush(stdout);
        if (file.find("model_model") != std::string::npos) {
            // STATS.tsv binarized this quantized volume (label 1 = every nonzero voxel); the
            // labels are the hippocampus-subfield ids of its label-names CSV.
            int64_t nonzero = 0;
            for (const auto& [label, n] : h) {
                if (label != 0) {
                    nonzero += n;
                    EXPECT_TRUE((label >= 1 && label <= 6) || (label >= 101 && label <= 106))
                        << label;
                }
            }
            EXPECT_EQ(nonzero, counts.at(1));
            continue;
        }
        for (const auto& [label, n] : counts) {
            EXPECT_EQ(h.count(label) ? h.at(label) : 0, n) << file << " label " << label;
        }
    }
}
