#include "io/image_io.h"

#include <itkImage.h>
#include <itkImageFileWriter.h>
#include <itkImageIOBase.h>
#include <itkImageIOFactory.h>
#include <itkMINCImageIOFactory.h>
#include <itkMetaImageIO.h>
#include <itkMetaImageIOFactory.h>
#include <itkNiftiImageIOFactory.h>
#include <itkNrrdImageIOFactory.h>
#include <itkTIFFImageIOFactory.h>

#include <zlib.h>

#include <algorithm>
#include <bit>
#include <array>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <mutex>
#include <new>
#include <sstream>
#include <vector>

#include "engine/errors.h"
#include "io/mgh_reader.h"
#include "io/minc_hdf5.h"

namespace voxsphere::io {

namespace detail {

std::string voxel_string(const engine::ImageFrame& frame, int64_t i) {
    const int64_t nx = std::max<int64_t>(frame.size[0], 1);
    const int64_t ny = std::max<int64_t>(frame.size[1], 1);
    std::ostringstream s;
    s << '(' << i % nx << ',' << (i / nx) % ny << ',' << i / (nx * ny) << ')';
    return s.str();
}

void check_frame(const engine::ImageFrame& frame, const std::string& path,
                 const ReadOptions& options) {
    for (int k = 0; k < 3; ++k) {
        if (frame.size[static_cast<size_t>(k)] <= 0) {
            throw engine::InvalidInput(path + ": empty image (size " +
                                       std::to_string(frame.size[static_cast<size_t>(k)]) +
                                       " along axis " + std::to_string(k) + ")");
        }
    }
    for (int k = 0; k < 3; ++k) {
        const double s = frame.spacing[static_cast<size_t>(k)];
        if (!(s > 0.0) || !std::isfinite(s)) {
            std::ostringstream m;
            m << path << ": invalid voxel spacing " << s << " along axis " << k
              << " (must be finite and positive)";
            throw engine::InvalidInput(m.str());
        }
    }
    // Overflow-safe product.
    const auto n0 = frame.size[0], n1 = frame.size[1], n2 = frame.size[2];
    const bool overflow = n0 > std::numeric_limits<int64_t>::max() / n1 ||
                          n0 * n1 > std::numeric_limits<int64_t>::max() / n2;
    if (overflow || (options.max_voxels > 0 && n0 * n1 * n2 > options.max_voxels)) {
        std::ostringstream m;
        m << path << ": image of " << n0 << 'x' << n1 << 'x' << n2 << " voxels exceeds the limit"
          << " of " << options.max_voxels << " voxels";
        throw engine::InvalidInput(m.str());
    }
}

}  // namespace detail

namespace {

std::string lower(std::string s) {
    std::transform(s.begin(), s.end(), s.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    return s;
}

bool ends_with(const std::string& s, const std::string& suffix) {
    return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// Known image extensions, longest first so ".nii.gz" wins over ".gz"-less forms.
constexpr std::array<const char*, 11> kExtensions{".nii.gz", ".nrrd", ".nhdr", ".tiff", ".nii",
                                                  ".mha",    ".mhd",  ".mnc",  ".mgz",  ".mgh",
                                                  ".tif"};

// Lower-case known extension of the file name, or "".
std::string image_extension(const std::string& path) {
    const std::string name = lower(std::filesystem::path(path).filename().string());
    for (const char* ext : kExtensions) {
        if (ends_with(name, ext) && name.size() > std::strlen(ext)) return ext;
    }
    return {};
}

std::string format_name(const std::string& ext) {
    if (ext == ".nii" || ext == ".nii.gz") return "NIfTI";
    if (ext == ".nrrd" || ext == ".nhdr") return "NRRD";
    if (ext == ".mha" || ext == ".mhd") return "MetaImage";
    if (ext == ".mnc") return "MINC";
    if (ext == ".tif" || ext == ".tiff") return "TIFF";
    return "MGH";
}

// ITK's factories are not registered automatically when ITK is linked without the generated
// IOFactoryRegisterManager headers (our CMake does not use ITK_USE_FILE), so register the
// ones we link explicitly, once.
void register_itk_factories() {
    static std::once_flag once;
    std::call_once(once, [] {
        itk::NiftiImageIOFactory::RegisterOneFactory();
        itk::NrrdImageIOFactory::RegisterOneFactory();
        itk::MetaImageIOFactory::RegisterOneFactory();
        itk::MINCImageIOFactory::RegisterOneFactory();
        itk::TIFFImageIOFactory::RegisterOneFactory();
    });
}

// ITK's exception text is multi-line (file, line, class; teem's NRRD errors add a chain of
// "[nrrd] function: why" lines): one line of the first meaningful line, without the
// "ITK ERROR: Class(0x...): " / "itk::ERROR: Class(0x...): " prefix, and, when it ends with ':',
// the last line of the chain (the root cause).
std::string one_line(const itk::ExceptionObject& e) {
    std::string text = e.GetDescription();
    if (text.empty()) text = e.what();
    std::istringstream in(text);
    std::vector<std::string> lines;
    for (std::string line; std::getline(in, line);) {
        const auto b = line.find_first_not_of(" \t\r");
        if (b == std::string::npos) continue;
        const auto last = line.find_last_not_of(" \t\r");
        line = line.substr(b, last - b + 1);
        for (const char* prefix : {"ITK ERROR: ", "itk::ERROR: "}) {
            if (line.rfind(prefix, 0) == 0) {
                const auto close = line.find("): ");
                line = close == std::string::npos ? line.substr(std::strlen(prefix))
                                                  : line.substr(close + 3);
            }
        }
        lines.push_back(line);
    }
    if (lines.empty()) return "ITK error";
    std::string first = lines.front();
    if (first.back() == ':' && lines.size() > 1) first += " " + lines.back();
    return first;
}

uint64_t file_size_or_zero(const std::string& path) {
    std::error_code ec;
    const auto n = std::filesystem::file_size(path, ec);
    return ec ? 0 : static_cast<uint64_t>(n);
}

// ITK's NIfTI reader (nifti1_io) and MetaImage reader report short reads only on stderr and
// return a zero-filled image, so check before reading that the file holds all the voxels.
// NIfTI-1: vox_offset + data bytes must be in the (decompressed) file. Also refuses bad pixdim.
void check_nifti_header(const std::string& path, bool gz, uint64_t data_bytes) {
    gzFile f = gzopen(path.c_str(), "rb");
    if (f == nullptr) throw engine::IoError(path + ": cannot open");
    std::array<unsigned char, 348> h{};
    const int got = gzread(f, h.data(), static_cast<unsigned>(h.size()));
    if (got != static_cast<int>(h.size())) {
        gzclose(f);
        throw engine::IoError(path + ": truncated NIfTI header");
    }
    uint32_t sizeof_hdr = 0;
    std::memcpy(&sizeof_hdr, h.data(), 4);
    uint32_t off_bits = 0;
    std::memcpy(&off_bits, h.data() + 108, 4);
    if (sizeof_hdr != 348) {
        if (__builtin_bswap32(sizeof_hdr) != 348) {  // NIfTI-2 or other: leave it to ITK
            gzclose(f);
            return;
        }
        off_bits = __builtin_bswap32(off_bits);
    }
    const bool swapped = sizeof_hdr != 348;
    // nifti1_io silently replaces zero or non-finite pixdim by 1; refuse them instead.
    for (size_t k = 1; k <= 3; ++k) {
        uint32_t bits = 0;
        std::memcpy(&bits, h.data() + 76 + 4 * k, 4);
        const float pixdim = std::bit_cast<float>(swapped ? __builtin_bswap32(bits) : bits);
        if (!std::isfinite(pixdim) || pixdim == 0.0f) {
            gzclose(f);
            std::ostringstream m;
            m << path << ": invalid voxel spacing " << pixdim << " along axis " << k - 1
              << " (NIfTI pixdim; must be finite and positive)";
            throw engine::InvalidInput(m.str());
        }
    }
    const float vox_offset = std::bit_cast<float>(off_bits);
    // Found by fuzz/image_read_fuzz: converting a vox_offset like 1.9e25 to an integer is
    // undefined behaviour; no file can hold data that far (nor at a NaN or negative offset).
    if (!(vox_offset >= 0.0f && vox_offset < 1e18f)) {
        gzclose(f);
        std::ostringstream m;
        m << path << ": invalid NIfTI vox_offset " << vox_offset;
        throw engine::IoError(m.str());
    }
    const uint64_t expected =
        std::max<uint64_t>(352, static_cast<uint64_t>(std::max(0.0f, vox_offset))) + data_bytes;
    if (!gz) {
        gzclose(f);
        if (file_size_or_zero(path) < expected) {
            throw engine::IoError(path + ": truncated NIfTI file (" +
                                  std::to_string(file_size_or_zero(path)) + " of " +
                                  std::to_string(expected) + " bytes)");
        }
        return;
    }
    // gzip trailer ISIZE = uncompressed size mod 2^32: a match is the common, cheap case;
    // otherwise decompress to count (multi-member files, or a cut/corrupt stream).
    bool ok = false;
    {
        std::ifstream in(path, std::ios::binary);
        in.seekg(-4, std::ios::end);
        unsigned char t[4] = {0, 0, 0, 0};
        if (in.read(reinterpret_cast<char*>(t), 4)) {
            const uint32_t isize = uint32_t{t[0]} | (uint32_t{t[1]} << 8) |
                                   (uint32_t{t[2]} << 16) | (uint32_t{t[3]} << 24);
            ok = isize == static_cast<uint32_t>(expected);
        }
    }
    if (!ok) {
        uint64_t total = h.size();
        std::vector<char> buf(1 << 20);
        int n = 0;
        while ((n = gzread(f, buf.data(), static_cast<unsigned>(buf.size()))) > 0) {
            total += static_cast<uint64_t>(n);
        }
        int err = Z_OK;
        gzerror(f, &err);
        if (n < 0 || err != Z_OK || total < expected) {
            gzclose(f);
            throw engine::IoError(path + ": truncated or corrupt gzip NIfTI file");
        }
    }
    gzclose(f);
}

// Found by fuzz/image_read_fuzz: a NIfTI sform offset of -1.7e38 (sform_code 1) kept ITK's
// NIfTI reader in vnl_svd (netlib ssvdc) for minutes while it derived the image's direction.
// Checked before ITK reads the header: the geometry nifti1_io uses (pixdim of the three
// axes; quatern_b..qoffset_z when qform_code > 0; srow_x..z when sform_code > 0) must be finite
// and within 1e9 (mm) in magnitude. The byte order is chosen as nifti1_io chooses it: by
// dim[0], which is 1 to 7 in the file's order. Other headers are left to ITK.
void check_nifti_geometry(const std::string& path) {
    gzFile f = gzopen(path.c_str(), "rb");
    if (f == nullptr) throw engine::IoError(path + ": cannot open");
    std::array<unsigned char, 348> h{};
    const int got = gzread(f, h.data(), static_cast<unsigned>(h.size()));
    gzclose(f);
    if (got != static_cast<int>(h.size())) return;  // check_nifti_header / ITK say why
    uint16_t dim0 = 0;
    std::memcpy(&dim0, h.data() + 40, 2);
    bool swapped = false;
    if (dim0 < 1 || dim0 > 7) {
        swapped = true;
        dim0 = __builtin_bswap16(dim0);
        if (dim0 < 1 || dim0 > 7) return;
    }
    auto i16 = [&](size_t at) {
        uint16_t v = 0;
        std::memcpy(&v, h.data() + at, 2);
        return static_cast<int16_t>(swapped ? __builtin_bswap16(v) : v);
    };
    auto f32 = [&](size_t at) {
        uint32_t v = 0;
        std::memcpy(&v, h.data() + at, 4);
        return std::bit_cast<float>(swapped ? __builtin_bswap32(v) : v);
    };
    auto check = [&](size_t first, size_t count, const char* field) {
        for (size_t k = 0; k < count; ++k) {
            const float v = f32(first + 4 * k);
            if (!std::isfinite(v) || std::fabs(v) > 1e9f) {
                std::ostringstream m;
                m << path << ": invalid NIfTI " << field << " value " << v << " (item " << k
                  << "; must be finite and at most 1e9 in magnitude)";
                throw engine::IoError(m.str());
            }
        }
    };
    for (size_t k = 0; k < 3; ++k) {  // the message of check_nifti_header for a bad spacing
        const float pixdim = f32(80 + 4 * k);
        if (!std::isfinite(pixdim)) {
            std::ostringstream m;
            m << path << ": invalid voxel spacing " << pixdim << " along axis " << k
              << " (NIfTI pixdim; must be finite and positive)";
            throw engine::InvalidInput(m.str());
        }
    }
    check(80, 3, "pixdim");
    if (i16(252) > 0) check(256, 6, "quatern/qoffset");
    if (i16(254) > 0) check(280, 12, "srow");
}

// MetaImage: the header names the data (LOCAL = after the header) and, when compressed, its
// compressed size.
void check_metaimage_complete(const std::string& path, uint64_t data_bytes) {
    std::ifstream in(path, std::ios::binary);
    std::string line;
    bool compressed = false;
    uint64_t compressed_size = 0;
    std::string data_file;
    uint64_t data_start = 0;
    while (std::getline(in, line)) {
        const auto eq = line.find('=');
        if (eq == std::string::npos) continue;
        std::string key = line.substr(0, eq), value = line.substr(eq + 1);
        auto trim = [](std::string& t) {
            const auto b = t.find_first_not_of(" \t\r");
            const auto e = t.find_last_not_of(" \t\r");
            t = b == std::string::npos ? std::string() : t.substr(b, e - b + 1);
        };
        trim(key);
        trim(value);
        if (key == "CompressedData") compressed = lower(value) == "true";
        if (key == "CompressedDataSize") compressed_size = std::strtoull(value.c_str(), nullptr, 10);
        if (key == "ElementDataFile") {
            data_file = value;
            data_start = static_cast<uint64_t>(in.tellg());
            break;
        }
    }
    if (data_file.empty() || lower(data_file).rfind("list", 0) == 0 ||
        data_file.find('%') != std::string::npos || data_file.find(' ') != std::string::npos) {
        return;  // header problems and multi-file layouts are left to ITK
    }
    uint64_t available = 0;
    if (lower(data_file) == "local") {
        available = file_size_or_zero(path) - std::min(file_size_or_zero(path), data_start);
    } else {
        const auto raw = std::filesystem::path(path).parent_path() / data_file;
        available = file_size_or_zero(raw.string());
    }
    const uint64_t need = compressed ? compressed_size : data_bytes;
    if (available < need) {
        throw engine::IoError(path + ": truncated MetaImage data (" + std::to_string(available) +
                              " of " + std::to_string(need) + " bytes)");
    }
}

// MetaIO (ITK 5.2) keeps the header's CompressedDataSize in a protected member without an
// accessor; a pointer to member formed in a derived class reads it from any MetaObject.
struct MetaObjectFields : MetaObject {
    static std::streamoff compressed_data_size(const MetaObject& m) {
        return m.*(&MetaObjectFields::m_CompressedDataSize);
    }
};

// Found by fuzz/image_read_fuzz: before ITK reads a MetaImage's elements, the sizes MetaIO will
// use, taken from MetaIO's own parse of the header (so no second parser can disagree with it):
// - the element count × channels × element size must be the image we sized (input.max_voxels),
//   else MetaIO would write past our buffer;
// - the data file (ElementDataFile, resolved as MetaIO does: the header's folder + name, then
//   name.gz and name.Z, which MetaIO reads as compressed) must be a regular file. An empty
//   ElementDataFile named the header's folder: ext4 reports a folder's size as 2^63 - 1, which
//   MetaIO took as the compressed size and allocated;
// - compressed data: MetaIO allocates CompressedDataSize bytes (or the data file's size when it
//   is 0), so it must be within the data file;
// - data in several files is refused: MetaIO reads a LIST's file names with s[s.length() - 1]
//   (an empty line read far out of bounds: SEGV, found by the fuzzer), passes a pattern's
//   name to printf-like formatting, and allocates per file when compressed.
void check_metaimage_data(itk::ImageIOBase& io, const std::string& path, uint64_t data_bytes,
                          const ReadOptions& options) {
    auto* mio = dynamic_cast<itk::MetaImageIO*>(&io);
    if (mio == nullptr) return;
    const MetaImage& m = *mio->GetMetaImagePointer();
    int element_size = 0;
    MET_SizeOfType(m.ElementType(), &element_size);
    // MetaImage::Quantity() is only set once MetaIO reads the elements: the product of DimSize.
    int64_t quantity = m.NDims() > 0 ? 1 : 0;
    for (int k = 0; k < m.NDims(); ++k) {
        const int64_t d = m.DimSize(k);
        if (d < 0 || (d > 0 && quantity > std::numeric_limits<int64_t>::max() / d)) {
            quantity = -1;
            break;
        }
        quantity *= d;
    }
    const int channels = m.ElementNumberOfChannels();
    if (quantity < 0 || (options.max_voxels > 0 && quantity > options.max_voxels) ||
        channels != 1 || element_size <= 0 ||
        static_cast<uint64_t>(quantity) * static_cast<uint64_t>(element_size) != data_bytes) {
        throw engine::IoError(path + ": inconsistent MetaImage header (" + std::to_string(quantity) +
                              " elements of " + std::to_string(element_size) + " bytes, " +
                              std::to_string(channels) + " channels, for an image of " +
                              std::to_string(data_bytes) + " bytes)");
    }
    const std::string name = m.ElementDataFileName();  // as MetaIO uses it (up to a NUL)
    bool compressed = m.CompressedData();
    std::string data_file;
    if (name == "LOCAL" || name == "Local" || name == "local") {
        data_file = path;
    } else if (name.rfind("LIST", 0) == 0 || name.find('%') != std::string::npos) {
        throw engine::IoError(path + ": MetaImage data in several files (ElementDataFile '" +
                              name.substr(0, std::min<size_t>(name.size(), 80)) +
                              "': a slice list or a file-name pattern) is not supported");
    } else {
        const auto slash = path.rfind('/');
        const std::string base = !name.empty() && name[0] == '/' ? name
                                 : slash == std::string::npos   ? name
                                                                : path.substr(0, slash + 1) + name;
        std::error_code ec;
        for (const char* suffix : {"", ".gz", ".Z"}) {
            const std::string candidate = base + suffix;
            if (!std::filesystem::exists(candidate, ec)) continue;
            if (!std::filesystem::is_regular_file(candidate, ec)) {
                throw engine::IoError(path + ": MetaImage data file '" + candidate +
                                      "' is not a regular file (ElementDataFile '" +
                                      name.substr(0, std::min<size_t>(name.size(), 80)) + "')");
            }
            data_file = candidate;
            if (suffix[0] != '\0') compressed = true;
            break;
        }
        if (data_file.empty()) {
            throw engine::IoError(path + ": MetaImage data file '" + base + "' not found");
        }
    }
    if (!compressed || !m.BinaryData()) return;
    const std::streamoff claimed = MetaObjectFields::compressed_data_size(m);
    const uint64_t size = file_size_or_zero(data_file);
    if (claimed < 0 || static_cast<uint64_t>(claimed) > size) {
        throw engine::IoError(path + ": truncated MetaImage data (CompressedDataSize " +
                              std::to_string(claimed) + ", the data file holds " +
                              std::to_string(size) + " bytes)");
    }
}

// Found by fuzz/image_read_fuzz: ITK's MetaIO reads NDims values for every per-axis field, so
// `NDims = 8888888888888888888888888888` keeps it parsing forever. Checked before ITK sees
// the header: NDims must be a small positive integer.
void check_metaimage_header(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::string chunk;
    size_t number = 0;
    while (std::getline(in, chunk)) {
        std::istringstream parts(chunk);  // MetaIO ends a line at '\r' too
        for (std::string line; std::getline(parts, line, '\r');) {
            ++number;
            // The field name as MetaIO compares it: up to '=' (or ':'), up to a NUL (found by
            // the fuzzer: "NDims\0= 55000000000006" is NDims to MetaIO), without blanks.
            auto name_of = [&](size_t sep) {
                std::string k = line.substr(0, sep);
                k = k.substr(0, k.find('\0'));
                k.erase(k.find_last_not_of(" \t") + 1);
                k.erase(0, std::min(k.size(), k.find_first_not_of(" \t")));
                return k;
            };
            const auto eq = line.find('=');
            const auto sep = line.find_first_of("=:");
            std::string key = name_of(eq);
            if (key != "NDims" && name_of(sep) == "NDims") key = "NDims";
            // Found by fuzz/image_read_fuzz: MetaIO copies a field's name and string values
            // (ObjectType, Comment, Name, ...) into 255-byte arrays with strcpy, so a longer
            // header line overflowed them (a 300-character field name: abort in __strcpy_chk).
            // ElementDataFile (a path, kept in a std::string) may be longer.
            const size_t limit = key == "ElementDataFile" ? 4000 : 254;
            if (line.size() > limit) {
                throw engine::IoError(path + ": MetaImage header line " + std::to_string(number) +
                                      " has " + std::to_string(line.size()) +
                                      " characters (at most " + std::to_string(limit) + ")");
            }
            if (key == "ElementDataFile") return;
            if (key != "NDims" || sep == std::string::npos) continue;
            const std::string value = line.substr((eq != std::string::npos ? eq : sep) + 1);
            // MetaIO reads the number as a double (so "1e9" is 10^9) and converts it to int.
            char* end = nullptr;
            const double n = std::strtod(value.c_str(), &end);
            if (end == value.c_str() || !(n >= 1.0 && n < 17.0)) {
                throw engine::IoError(path + ": invalid MetaImage NDims '" +
                                      value.substr(0, std::min<size_t>(value.size(), 40)) +
                                      "' (expected 1 to 16)");
            }
        }
    }
}

// NRRD with raw data in the same file (no "data file:" line): the data after the header's
// blank line must hold every voxel; teem reports a short read only as a chain of messages.
void check_nrrd_complete(const std::string& path, uint64_t data_bytes) {
    std::ifstream in(path, std::ios::binary);
    std::string line;
    std::string encoding;
    while (std::getline(in, line)) {
        if (!line.empty() && line.back() == '\r') line.pop_back();
        if (line.empty()) break;  // end of the header
        const auto colon = line.find(':');
        if (colon == std::string::npos) continue;
        std::string key = lower(line.substr(0, colon));
        std::string value = line.substr(colon + 1);
        const auto b = value.find_first_not_of(" \t");
        value = b == std::string::npos ? std::string() : lower(value.substr(b));
        if (key == "data file" || key == "datafile") return;  // detached: left to ITK
        if (key == "encoding") encoding = value;
    }
    if (!in || encoding != "raw") return;  // header problems and compressed data: ITK
    const uint64_t start = static_cast<uint64_t>(in.tellg());
    const uint64_t size = file_size_or_zero(path);
    const uint64_t available = size - std::min(size, start);
    if (available < data_bytes) {
        throw engine::IoError(path + ": truncated NRRD data (" + std::to_string(available) +
                              " of " + std::to_string(data_bytes) + " bytes)");
    }
}

// ITK 5.2's TIFFImageIO detects 32-bit integer samples but cannot read them (they come back
// as zeros), and 32-bit label stacks are common (instance segmentations). This reads baseline
// strip-organized grayscale stacks of 32-bit integers: uncompressed, Deflate (zlib) or
// PackBits, no predictor.
class TiffFile {
public:
    TiffFile(const std::string& path) : path_(path) {
        std::ifstream in(path, std::ios::binary);
        data_.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
        if (data_.size() < 8) fail("truncated TIFF header");
        if (data_[0] == 'I' && data_[1] == 'I') {
            big_ = false;
        } else if (data_[0] == 'M' && data_[1] == 'M') {
            big_ = true;
        } else {
            fail("not a TIFF file");
        }
        if (u16(2) != 42) fail("not a classic TIFF file (BigTIFF is not supported here)");
    }

    // Reads all pages into dst (#pages × width × height 32-bit values, x fastest).
    void read_int32_pages(uint32_t* dst, uint64_t width, uint64_t height, uint64_t pages) {
        uint64_t ifd = u32(4);
        const uint64_t page_values = width * height;
        for (uint64_t page = 0; page < pages; ++page) {
            if (ifd == 0) fail("fewer pages than announced");
            read_page(ifd, dst + page * page_values, width, height);
            const uint64_t count = u16(ifd);
            ifd = u32(ifd + 2 + 12 * count);
        }
    }

private:
    [[noreturn]] void fail(const std::string& why) const {
        throw engine::IoError(path_ + ": " + why);
    }
    void need(uint64_t at, uint64_t n) const {
        if (at + n > data_.size()) fail("truncated TIFF file");
    }
    uint32_t u16(uint64_t at) const {
        need(at, 2);
        const auto* p = reinterpret_cast<const unsigned char*>(data_.data() + at);
        return big_ ? (uint32_t{p[0]} << 8) | p[1] : (uint32_t{p[1]} << 8) | p[0];
    }
    uint32_t u32(uint64_t at) const {
        need(at, 4);
        const auto* p = reinterpret_cast<const unsigned char*>(data_.data() + at);
        return big_ ? (uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) | (uint32_t{p[2]} << 8) | p[3]
                    : (uint32_t{p[3]} << 24) | (uint32_t{p[2]} << 16) | (uint32_t{p[1]} << 8) | p[0];
    }
    // Values of a SHORT/LONG tag (count values inline or at an offset).
    std::vector<uint64_t> values(uint64_t entry) const {
        const uint32_t type = u16(entry + 2);
        const uint64_t count = u32(entry + 4);
        const uint64_t size = type == 3 ? 2 : 4;
        if (type != 3 && type != 4) fail("unexpected TIFF tag type");
        const uint64_t at = count * size <= 4 ? entry + 8 : u32(entry + 8);
        std::vector<uint64_t> v(count);
        for (uint64_t i = 0; i < count; ++i) v[i] = size == 2 ? u16(at + 2 * i) : u32(at + 4 * i);
        return v;
    }
    void read_page(uint64_t ifd, uint32_t* dst, uint64_t width, uint64_t height) {
        const uint64_t count = u16(ifd);
        std::vector<uint64_t> offsets, counts;
        uint64_t w = 0, h = 0, bits = 1, compression = 1, rows = height, predictor = 1, spp = 1;
        for (uint64_t i = 0; i < count; ++i) {
            const uint64_t e = ifd + 2 + 12 * i;
            const uint32_t tag = u16(e);
            if (tag == 256) w = values(e)[0];
            if (tag == 257) h = values(e)[0];
            if (tag == 258) bits = values(e)[0];
            if (tag == 259) compression = values(e)[0];
            if (tag == 273) offsets = values(e);
            if (tag == 277) spp = values(e)[0];
            if (tag == 278) rows = values(e)[0];
            if (tag == 279) counts = values(e);
            if (tag == 317) predictor = values(e)[0];
            if (tag == 322) fail("tiled TIFF with 32-bit samples is not supported");
        }
        if (w != width || h != height || bits != 32 || spp != 1) fail("inconsistent TIFF pages");
        if (predictor != 1) fail("TIFF predictor is not supported for 32-bit samples");
        if (offsets.size() != counts.size() || offsets.empty()) fail("TIFF without strips");
        std::vector<unsigned char> page;
        page.reserve(width * height * 4);
        std::vector<unsigned char> strip;
        for (size_t s = 0; s < offsets.size(); ++s) {
            need(offsets[s], counts[s]);
            const auto* src = reinterpret_cast<const unsigned char*>(data_.data() + offsets[s]);
            const uint64_t rows_here = std::min<uint64_t>(rows, height - std::min(height, s * rows));
            const uint64_t expect = rows_here * width * 4;
            if (compression == 1) {
                page.insert(page.end(), src, src + std::min(counts[s], expect));
            } else if (compression == 8 || compression == 32946) {
                strip.assign(expect, 0);
                uLongf out_len = static_cast<uLongf>(expect);
                if (uncompress(strip.data(), &out_len, src, static_cast<uLong>(counts[s])) != Z_OK ||
                    out_len != expect) {
                    fail("corrupt Deflate strip in TIFF file");
                }
                page.insert(page.end(), strip.begin(), strip.end());
            } else if (compression == 32773) {
                uint64_t i = 0;
                const uint64_t start = page.size();
                while (i < counts[s] && page.size() - start < expect) {
                    const auto n = static_cast<int8_t>(src[i++]);
                    if (n >= 0) {
                        const uint64_t len = std::min<uint64_t>(uint64_t(n) + 1, counts[s] - i);
                        page.insert(page.end(), src + i, src + i + len);
                        i += len;
                    } else if (n != -128 && i < counts[s]) {
                        page.insert(page.end(), static_cast<size_t>(1 - n), src[i++]);
                    }
                }
            } else {
                fail("unsupported TIFF compression " + std::to_string(compression));
            }
        }
        if (page.size() < width * height * 4) fail("truncated TIFF strip data");
        for (uint64_t i = 0; i < width * height; ++i) {
            const unsigned char* p = page.data() + 4 * i;
            dst[i] = big_ ? (uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) | (uint32_t{p[2]} << 8) | p[3]
                          : (uint32_t{p[3]} << 24) | (uint32_t{p[2]} << 16) | (uint32_t{p[1]} << 8) | p[0];
        }
    }

    std::string path_;
    std::string data_;
    bool big_ = false;
};

// Reads the voxels into the labels' own array, which is then the only full-size one: values
// of up to 4 bytes are read into its first n·sizeof(T) bytes and widened in place (from the
// last voxel down, so that no value is overwritten before it is read; 4-byte values in
// increasing order, so that the first offending voxel is the one to_labels names). 8-byte
// values go through an array of their own.
template <typename T>
void read_and_convert(itk::ImageIOBase& io, int64_t buffer_voxels, const engine::ImageFrame& fr,
                      const std::string& path, std::vector<int32_t>& out) {
    const auto n = static_cast<size_t>(buffer_voxels);
    if constexpr (sizeof(T) <= sizeof(int32_t)) {
        out.assign(n, 0);
        io.Read(out.data());
        const auto* bytes = reinterpret_cast<const unsigned char*>(out.data());
        if constexpr (sizeof(T) == sizeof(int32_t)) {
            for (size_t i = 0; i < n; ++i) {
                T v;
                std::memcpy(&v, bytes + i * sizeof(T), sizeof(T));
                if (!detail::is_label_value(v))
                    detail::throw_not_label(v, fr, path, static_cast<int64_t>(i));
                out[i] = static_cast<int32_t>(v);
            }
        } else {
            for (size_t i = n; i-- > 0;) {
                T v;
                std::memcpy(&v, bytes + i * sizeof(T), sizeof(T));
                out[i] = static_cast<int32_t>(v);
            }
        }
    } else {
        std::vector<T> buf(n);
        io.Read(buf.data());
        detail::to_labels(buf.data(), fr, path, out);
    }
}

engine::LabelImage read_with_itk(const std::string& path, const std::string& ext,
                                 const ReadOptions& options) {
    if (ext == ".mha" || ext == ".mhd") check_metaimage_header(path);
    if (ext == ".nii" || ext == ".nii.gz") check_nifti_geometry(path);
    register_itk_factories();
    itk::ImageIOBase::Pointer io =
        itk::ImageIOFactory::CreateImageIO(path.c_str(), itk::IOFileModeEnum::ReadMode);
    if (io.IsNull()) {
        throw engine::IoError(path + ": not a readable " + format_name(ext) +
                              " file (unrecognized or corrupt header)");
    }
    io->SetFileName(path);
    try {
        io->ReadImageInformation();
    } catch (const itk::ExceptionObject& e) {
        throw engine::IoError(path + ": " + one_line(e));
    }

    const unsigned ndim = io->GetNumberOfDimensions();
    if (ndim < 3) {
        throw engine::InvalidInput(path + ": " + std::to_string(ndim) +
                                   "D image; expected a 3D label image");
    }
    for (unsigned k = 3; k < ndim; ++k) {
        if (io->GetDimensions(k) > 1) {
            throw engine::InvalidInput(path + ": " + std::to_string(ndim) + "D image with " +
                                       std::to_string(io->GetDimensions(k)) +
                                       " time points (axis " + std::to_string(k) +
                                       "); expected a 3D label image");
        }
    }
    if (io->GetNumberOfComponents() != 1) {
        throw engine::InvalidInput(path + ": pixels with " +
                                   std::to_string(io->GetNumberOfComponents()) + " components (" +
                                   itk::ImageIOBase::GetPixelTypeAsString(io->GetPixelType()) +
                                   "); expected a scalar label image");
    }

    engine::LabelImage image;
    image.source = path;
    auto& fr = image.frame;
    for (unsigned k = 0; k < 3; ++k) {
        fr.size[k] = static_cast<int64_t>(io->GetDimensions(k));
        fr.spacing[k] = io->GetSpacing(k);
        fr.origin[k] = io->GetOrigin(k);
        const std::vector<double> axis = io->GetDirection(k);
        for (unsigned r = 0; r < 3; ++r) fr.direction[3 * r + k] = axis[r];
    }
    if (ext == ".mnc") {  // ITK's MINCImageIO keeps MINC's RAS world; use LPS like the rest
        for (size_t r = 0; r < 2; ++r) {
            fr.origin[r] = -fr.origin[r];
            for (size_t c = 0; c < 3; ++c) fr.direction[3 * r + c] = -fr.direction[3 * r + c];
        }
    }
    detail::check_frame(fr, path, options);

    itk::ImageIORegion region(ndim);
    for (unsigned k = 0; k < ndim; ++k) {
        region.SetIndex(k, 0);
        region.SetSize(k, io->GetDimensions(k));
    }
    io->SetIORegion(region);
    const int64_t n = fr.voxel_count();
    const uint64_t data_bytes = static_cast<uint64_t>(n) * io->GetComponentSize();
    if (ext == ".nii" || ext == ".nii.gz") check_nifti_header(path, ext == ".nii.gz", data_bytes);
    if (ext == ".mha" || ext == ".mhd") {
        check_metaimage_data(*io, path, data_bytes, options);
        check_metaimage_complete(path, data_bytes);
    }
    if (ext == ".nrrd") check_nrrd_complete(path, data_bytes);
    using C = itk::IOComponentEnum;
    if ((ext == ".tif" || ext == ".tiff") &&
        (io->GetComponentType() == C::INT || io->GetComponentType() == C::UINT)) {
        // The pages are read into the labels' own array (int32 and uint32 may alias).
        image.labels.assign(static_cast<size_t>(n), 0);
        auto* words = reinterpret_cast<uint32_t*>(image.labels.data());
        TiffFile(path).read_int32_pages(words, static_cast<uint64_t>(fr.size[0]),
                                        static_cast<uint64_t>(fr.size[1]),
                                        static_cast<uint64_t>(fr.size[2]));
        if (io->GetComponentType() == C::UINT) {
            for (int64_t i = 0; i < n; ++i)
                if (!detail::is_label_value(words[i]))
                    detail::throw_not_label(words[i], fr, path, i);
        }
        return image;
    }
    try {
        switch (io->GetComponentType()) {
            case C::UCHAR: read_and_convert<uint8_t>(*io, n, fr, path, image.labels); break;
            case C::CHAR: read_and_convert<int8_t>(*io, n, fr, path, image.labels); break;
            case C::USHORT: read_and_convert<uint16_t>(*io, n, fr, path, image.labels); break;
            case C::SHORT: read_and_convert<int16_t>(*io, n, fr, path, image.labels); break;
            case C::UINT: read_and_convert<uint32_t>(*io, n, fr, path, image.labels); break;
            case C::INT: read_and_convert<int32_t>(*io, n, fr, path, image.labels); break;
            case C::ULONG: read_and_convert<unsigned long>(*io, n, fr, path, image.labels); break;
            case C::LONG: read_and_convert<long>(*io, n, fr, path, image.labels); break;
            case C::ULONGLONG:
                read_and_convert<unsigned long long>(*io, n, fr, path, image.labels);
                break;
            case C::LONGLONG: read_and_convert<long long>(*io, n, fr, path, image.labels); break;
            case C::FLOAT: read_and_convert<float>(*io, n, fr, path, image.labels); break;
            case C::DOUBLE: read_and_convert<double>(*io, n, fr, path, image.labels); break;
            default:
                throw engine::InvalidInput(path + ": unsupported voxel type " +
                                           itk::ImageIOBase::GetComponentTypeAsString(
                                               io->GetComponentType()));
        }
    } catch (const itk::ExceptionObject& e) {
        throw engine::IoError(path + ": " + one_line(e));
    }
    return image;
}

template <typename T>
void write_as(const engine::LabelImage& image, const std::string& path, itk::ImageIOBase* io) {
    using Image = itk::Image<T, 3>;
    auto img = Image::New();
    typename Image::RegionType region;
    typename Image::SpacingType spacing;
    typename Image::PointType origin;
    typename Image::DirectionType direction;
    const auto& fr = image.frame;
    for (unsigned k = 0; k < 3; ++k) {
        region.SetSize(k, static_cast<itk::SizeValueType>(fr.size[k]));
        spacing[k] = fr.spacing[k];
        origin[k] = fr.origin[k];
        for (unsigned c = 0; c < 3; ++c) direction(k, c) = fr.direction[3 * k + c];
    }
    img->SetRegions(region);
    img->SetSpacing(spacing);
    img->SetOrigin(origin);
    img->SetDirection(direction);
    img->Allocate();
    T* dst = img->GetBufferPointer();
    for (size_t i = 0; i < image.labels.size(); ++i) dst[i] = static_cast<T>(image.labels[i]);

    auto writer = itk::ImageFileWriter<Image>::New();
    writer->SetFileName(path);
    writer->SetImageIO(io);
    writer->SetInput(img);
    writer->SetUseCompression(true);
    writer->Update();
}

// Any ITK exception that escapes read_with_itk's own handlers (found by fuzz/image_read_fuzz:
// a MetaImage ElementType ITK does not know made GetComponentSize throw, which terminated the
// process) is an IoError naming the file.
engine::LabelImage read_with_itk_checked(const std::string& path, const std::string& ext,
                                         const ReadOptions& options) {
    try {
        return read_with_itk(path, ext, options);
    } catch (const itk::ExceptionObject& e) {
        throw engine::IoError(path + ": " + one_line(e));
    } catch (const std::bad_alloc&) {
        // Found by fuzz/image_read_fuzz: a corrupt compressed MetaImage header makes ITK's MetaIO
        // allocate 2^63 bytes; the user saw "std::bad_alloc" without the file.
        throw engine::IoError(path + ": the header asks for more memory than there is "
                                     "(corrupt header?)");
    }
}

}  // namespace

engine::LabelImage read_label_image(const std::string& path, const ReadOptions& options) {
    std::error_code ec;
    if (!std::filesystem::exists(path, ec)) throw engine::IoError(path + ": no such file");
    if (std::filesystem::is_directory(path, ec)) {
        throw engine::IoError(path + ": is a directory, not an image file");
    }
    if (!std::ifstream(path, std::ios::binary)) throw engine::IoError(path + ": cannot open");
    const std::string ext = image_extension(path);
    if (ext.empty()) throw engine::IoError(path + ": unsupported or unrecognized image format");
    if (ext == ".mgh" || ext == ".mgz") return detail::read_mgh(path, options);
    if (ext == ".mnc") {
        // MINC2 (HDF5) files are read with the HDF5 C API: ITK's MINCImageIO (libminc) reads
        // the CoBrALab atlases too, but 2.5x slower (34 s vs 13 s for 489x734x503). MINC1
        // (NetCDF) files go through ITK.
        if (detail::is_hdf5_file(path)) return detail::read_minc_hdf5(path, options);
        std::ifstream in(path, std::ios::binary);
        char magic[3] = {0, 0, 0};
        if (!in.read(magic, 3) || std::string(magic, 3) != "CDF") {
            throw engine::IoError(path + ": not a MINC file (neither HDF5 nor NetCDF)");
        }
        return read_with_itk_checked(path, ext, options);
    }
    return read_with_itk_checked(path, ext, options);
}

void write_label_image(const engine::LabelImage& image, const std::string& path) {
    const std::string ext = image_extension(path);
    if (ext != ".nii" && ext != ".nii.gz" && ext != ".nrrd" && ext != ".nhdr" && ext != ".mha" &&
        ext != ".mhd") {
        throw engine::IoError(path + ": cannot write this format (use .nii, .nii.gz, .nrrd, " +
                              ".nhdr, .mha or .mhd)");
    }
    if (static_cast<int64_t>(image.labels.size()) != image.frame.voxel_count()) {
        throw engine::InvalidInput(path + ": label array has " +
                                   std::to_string(image.labels.size()) + " values for " +
                                   std::to_string(image.frame.voxel_count()) + " voxels");
    }
    register_itk_factories();
    itk::ImageIOBase::Pointer io =
        itk::ImageIOFactory::CreateImageIO(path.c_str(), itk::IOFileModeEnum::WriteMode);
    if (io.IsNull()) throw engine::IoError(path + ": no ITK writer for this format");
    const auto parent = std::filesystem::path(path).parent_path();
    std::error_code ec;
    if (!parent.empty() && !std::filesystem::is_directory(parent, ec)) {
        throw engine::IoError(path + ": cannot write: directory does not exist");
    }
    std::filesystem::remove(path, ec);  // so that a silent writer failure is detected below
    int32_t lo = 0, hi = 0;
    if (!image.labels.empty()) {
        const auto [mn, mx] = std::minmax_element(image.labels.begin(), image.labels.end());
        lo = *mn;
        hi = *mx;
    }
    try {
        if (lo >= 0 && hi <= 255) {
            write_as<uint8_t>(image, path, io);
        } else if (lo >= std::numeric_limits<int16_t>::min() &&
                   hi <= std::numeric_limits<int16_t>::max()) {
            write_as<int16_t>(image, path, io);
        } else {
            write_as<int32_t>(image, path, io);
        }
    } catch (const itk::ExceptionObject& e) {
        throw engine::IoError(path + ": cannot write: " + one_line(e));
    }
    // nifti1_io reports open failures on stderr only.
    if (!std::filesystem::exists(path, ec) || file_size_or_zero(path) == 0) {
        throw engine::IoError(path + ": cannot write (file not created)");
    }
}

std::string file_stem(const std::string& path) {
    const std::string name = std::filesystem::path(path).filename().string();
    const std::string ext = image_extension(path);
    return name.substr(0, name.size() - ext.size());
}

engine::LabelImage label_image_from_values(const void* values, ValueType type,
                                           const engine::ImageFrame& frame,
                                           const std::string& where, const ReadOptions& options) {
    detail::check_frame(frame, where, options);
    for (double v : frame.origin)
        if (!std::isfinite(v)) throw engine::InvalidInput(where + ": origin is not finite");
    for (double v : frame.direction)
        if (!std::isfinite(v)) throw engine::InvalidInput(where + ": direction is not finite");
    engine::LabelImage image;
    image.frame = frame;
    image.source = where;
    auto convert = [&]<class T>(T) {
        detail::to_labels(static_cast<const T*>(values), frame, where, image.labels);
    };
    switch (type) {
        case ValueType::u8: convert(uint8_t{}); break;
        case ValueType::i8: convert(int8_t{}); break;
        case ValueType::u16: convert(uint16_t{}); break;
        case ValueType::i16: convert(int16_t{}); break;
        case ValueType::u32: convert(uint32_t{}); break;
        case ValueType::i32: convert(int32_t{}); break;
        case ValueType::u64: convert(uint64_t{}); break;
        case ValueType::i64: convert(int64_t{}); break;
        case ValueType::f32: convert(float{}); break;
        case ValueType::f64: convert(double{}); break;
    }
    return image;
}

}  // namespace voxsphere::io
