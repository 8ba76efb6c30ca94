// FreeSurfer MGH / MGZ reader.
//
// Hand-written because Debian's ITK 5.2 is built without the MGH module and no other Debian
// library reads the format. The format (FreeSurfer's mghformat.c) is:
//   big-endian header, 284 bytes in all:
//     int32 version (= 1), width, height, depth, nframes, type, dof
//     int16 goodRASflag
//     float32 spacing[3]                       (only meaningful when goodRASflag > 0)
//     float32 Mdc[9] = x_r x_a x_s y_r y_a y_s z_r z_a z_s   (columns: direction of each axis)
//     float32 c_ras[3]                         (RAS of the centre voxel (width/2, height/2, ...))
//     zero padding up to byte 284
//   then width*height*depth*nframes values of `type` (0 uchar, 1 int32, 3 float32, 4 int16),
//   big-endian, x fastest, then y, z, frame; optional trailing tags are ignored.
// .mgz is the same stream gzip-compressed; zlib's gzread reads both transparently.
// vox2ras = [Mdc·diag(spacing) | c_ras − Mdc·diag(spacing)·(size/2)] (FreeSurfer's standard
// formula). RAS is then turned into ITK's LPS (x and y negated) so that an .mgz and a .nii of
// the same subject, read through ITK, share physical coordinates.
#include "io/mgh_reader.h"

#include <zlib.h>

#include <array>
#include <bit>
#include <cstring>
#include <memory>

namespace voxsphere::io::detail {

namespace {

constexpr size_t kHeaderBytes = 284;

uint32_t be32(const unsigned char* p) {
    return (uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) | (uint32_t{p[2]} << 8) | uint32_t{p[3]};
}
int32_t be_i32(const unsigned char* p) { return static_cast<int32_t>(be32(p)); }
int16_t be_i16(const unsigned char* p) {
    return static_cast<int16_t>(static_cast<uint16_t>((p[0] << 8) | p[1]));
}
float be_f32(const unsigned char* p) { return std::bit_cast<float>(be32(p)); }

struct GzFile {
    gzFile f = nullptr;
    ~GzFile() {
        if (f != nullptr) gzclose(f);
    }
};

// Reads exactly n bytes; false on a short read (truncated file).
bool read_exact(gzFile f, unsigned char* dst, size_t n) {
    while (n > 0) {
        const unsigned chunk = static_cast<unsigned>(std::min<size_t>(n, size_t{1} << 30));
        const int got = gzread(f, dst, chunk);
        if (got <= 0) return false;
        dst += got;
        n -= static_cast<size_t>(got);
    }
    return true;
}

// Big-endian values straight to labels (no array of T between the bytes and the labels).
template <typename T>
void convert_be(const std::vector<unsigned char>& raw, const engine::ImageFrame& frame,
                const std::string& path, std::vector<int32_t>& out) {
    const size_t n = static_cast<size_t>(frame.voxel_count());
    out.resize(n);
    for (size_t i = 0; i < n; ++i) {
        const unsigned char* p = raw.data() + i * sizeof(T);
        T v;
        if constexpr (sizeof(T) == 1) {
            v = static_cast<T>(p[0]);
        } else if constexpr (sizeof(T) == 2) {
            v = static_cast<T>(be_i16(p));
        } else if constexpr (std::is_floating_point_v<T>) {
            v = be_f32(p);
        } else {
            v = be_i32(p);
        }
        if (!is_label_value(v)) throw_not_label(v, frame, path, static_cast<int64_t>(i));
        out[i] = static_cast<int32_t>(v);
    }
}

}  // namespace

engine::LabelImage read_mgh(const std::string& path, const ReadOptions& options) {
    GzFile gz;
    gz.f = gzopen(path.c_str(), "rb");
    if (gz.f == nullptr) throw engine::IoError(path + ": cannot open");
    gzbuffer(gz.f, 1 << 18);
    std::array<unsigned char, kHeaderBytes> h{};
    if (!read_exact(gz.f, h.data(), h.size())) {
        throw engine::IoError(path + ": truncated MGH header (not an MGH/MGZ file?)");
    }
    const int32_t version = be_i32(&h[0]);
    const std::array<int32_t, 3> dims{be_i32(&h[4]), be_i32(&h[8]), be_i32(&h[12])};
    const int32_t nframes = be_i32(&h[16]);
    const int32_t type = be_i32(&h[20]);
    const int16_t good_ras = be_i16(&h[28]);
    if (version != 1 || dims[0] <= 0 || dims[1] <= 0 || dims[2] <= 0 || nframes <= 0) {
        throw engine::IoError(path + ": not an MGH/MGZ file (bad header)");
    }
    if (nframes > 1) {
        throw engine::InvalidInput(path + ": 4D image with " + std::to_string(nframes) +
                                   " frames; expected a 3D label image");
    }
    size_t bytes_per_voxel = 0;
    switch (type) {
        case 0: bytes_per_voxel = 1; break;
        case 1: bytes_per_voxel = 4; break;
        case 3: bytes_per_voxel = 4; break;
        case 4: bytes_per_voxel = 2; break;
        default:
            throw engine::InvalidInput(path + ": unsupported MGH data type " +
                                       std::to_string(type) + "; not a label image");
    }

    engine::LabelImage image;
    image.source = path;
    auto& fr = image.frame;
    fr.size = {dims[0], dims[1], dims[2]};
    // Column-major Mdc in the file (x_r x_a x_s = first column); FreeSurfer's default
    // (coronal) orientation when goodRASflag is not set.
    std::array<double, 9> mdc{-1, 0, 0, 0, 0, -1, 0, 1, 0};  // file order: x_ras, y_ras, z_ras
    std::array<double, 3> c_ras{0, 0, 0};
    for (int k = 0; k < 3; ++k) fr.spacing[k] = be_f32(&h[30 + 4 * static_cast<size_t>(k)]);
    if (good_ras > 0) {
        for (size_t k = 0; k < 9; ++k) mdc[k] = be_f32(&h[42 + 4 * k]);
        for (size_t k = 0; k < 3; ++k) c_ras[k] = be_f32(&h[78 + 4 * k]);
    } else {
        fr.spacing = {1.0, 1.0, 1.0};
    }
    check_frame(fr, path, options);

    // direction (row-major, columns = axes): D[r][c] = mdc[3c + r].
    std::array<double, 3> p0 = c_ras;
    for (size_t r = 0; r < 3; ++r) {
        for (size_t c = 0; c < 3; ++c) {
            fr.direction[3 * r + c] = mdc[3 * c + r];
            p0[r] -= mdc[3 * c + r] * fr.spacing[c] * (static_cast<double>(fr.size[c]) / 2.0);
        }
    }
    fr.origin = p0;
    for (size_t r = 0; r < 2; ++r) {  // RAS → LPS
        fr.origin[r] = -fr.origin[r];
        for (size_t c = 0; c < 3; ++c) fr.direction[3 * r + c] = -fr.direction[3 * r + c];
    }

    const size_t nbytes = static_cast<size_t>(fr.voxel_count()) * bytes_per_voxel;
    std::vector<unsigned char> raw(nbytes);
    if (!read_exact(gz.f, raw.data(), nbytes)) {
        throw engine::IoError(path + ": truncated MGH data (expected " + std::to_string(nbytes) +
                              " bytes of voxels)");
    }
    switch (type) {
        case 0: convert_be<uint8_t>(raw, fr, path, image.labels); break;
        case 1: convert_be<int32_t>(raw, fr, path, image.labels); break;
        case 3: convert_be<float>(raw, fr, path, image.labels); break;
        default: convert_be<int16_t>(raw, fr, path, image.labels); break;
    }
    return image;
}

}  // namespace voxsphere::io::detail
