#include "io/mesh_io.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cctype>
#include <charconv>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iomanip>
#include <iterator>
#include <sstream>
#include <string_view>
#include <vector>

#include "engine/errors.h"

namespace voxsphere::io {

namespace {

void check_arrays(const std::string& path, std::span<const double> vertices,
                  std::span<const int32_t> triangles) {
    if (vertices.size() % 3 != 0 || triangles.size() % 3 != 0) {
        throw engine::InvalidInput(path + ": vertex and triangle arrays must have 3 entries each");
    }
    const auto nv = static_cast<int64_t>(vertices.size() / 3);
    for (const int32_t t : triangles) {
        if (t < 0 || t >= nv) {
            throw engine::InvalidInput(path + ": triangle index " + std::to_string(t) +
                                       " outside [0, " + std::to_string(nv) + ")");
        }
    }
}

void finish(std::ofstream& out, const std::string& path) {
    out.flush();
    if (!out) throw engine::IoError(path + ": write failed (disk full or I/O error)");
    out.close();
    if (!out) throw engine::IoError(path + ": write failed on close");
}

void write_ply(const std::string& path, std::span<const double> v, std::span<const int32_t> t) {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    if (!out) throw engine::IoError(path + ": cannot open for writing");
    out << "ply\nformat binary_little_endian 1.0\ncomment written by voxsphere\n"
        << "element vertex " << v.size() / 3 << "\nproperty double x\nproperty double y\n"
        << "property double z\nelement face " << t.size() / 3
        << "\nproperty list uchar int vertex_indices\nend_header\n";
    static_assert(std::endian::native == std::endian::little, "PLY writer assumes little-endian");
    out.write(reinterpret_cast<const char*>(v.data()),
              static_cast<std::streamsize>(v.size() * sizeof(double)));
    std::vector<char> faces(t.size() / 3 * 13);
    for (size_t f = 0; f < t.size() / 3; ++f) {
        char* p = faces.data() + 13 * f;
        p[0] = 3;
        std::memcpy(p + 1, t.data() + 3 * f, 12);
    }
    out.write(faces.data(), static_cast<std::streamsize>(faces.size()));
    finish(out, path);
}

void write_obj(const std::string& path, std::span<const double> v, std::span<const int32_t> t) {
    std::ofstream out(path, std::ios::trunc);
    if (!out) throw engine::IoError(path + ": cannot open for writing");
    out << "# written by voxsphere\n";
    char line[128];
    for (size_t i = 0; i < v.size(); i += 3) {
        const int n = std::snprintf(line, sizeof line, "v %.17g %.17g %.17g\n", v[i], v[i + 1],
                                    v[i + 2]);
        out.write(line, n);
    }
    for (size_t i = 0; i < t.size(); i += 3) {
        const int n = std::snprintf(line, sizeof line, "f %d %d %d\n", t[i] + 1, t[i + 1] + 1,
                                    t[i + 2] + 1);
        out.write(line, n);
    }
    finish(out, path);
}

void write_vtk(const std::string& path, std::span<const double> v, std::span<const int32_t> t,
               std::span<const PointArray> arrays = {}) {
    for (const auto& a : arrays) {
        if (a.values.size() != v.size() / 3)
            throw engine::InvalidInput(path + ": point array '" + a.name + "' has " +
                                       std::to_string(a.values.size()) + " values for " +
                                       std::to_string(v.size() / 3) + " points");
        if (a.name.empty() || std::any_of(a.name.begin(), a.name.end(), [](char c) {
                return std::isspace(static_cast<unsigned char>(c)) != 0;
            }))
            throw engine::InvalidInput(path + ": point array name '" + a.name +
                                       "' is empty or has white space");
    }
    std::ofstream out(path, std::ios::trunc);
    if (!out) throw engine::IoError(path + ": cannot open for writing");
    out << "# vtk DataFile Version 4.2\nwritten by voxsphere\nASCII\nDATASET POLYDATA\nPOINTS "
        << v.size() / 3 << " double\n";
    char line[128];
    for (size_t i = 0; i < v.size(); i += 3) {
        const int n = std::snprintf(line, sizeof line, "%.17g %.17g %.17g\n", v[i], v[i + 1],
                                    v[i + 2]);
        out.write(line, n);
    }
    out << "POLYGONS " << t.size() / 3 << ' ' << t.size() / 3 * 4 << '\n';
    for (size_t i = 0; i < t.size(); i += 3) {
        const int n = std::snprintf(line, sizeof line, "3 %d %d %d\n", t[i], t[i + 1], t[i + 2]);
        out.write(line, n);
    }
    if (!arrays.empty()) {
        out << "POINT_DATA " << v.size() / 3 << "\nFIELD FieldData " << arrays.size() << '\n';
        for (const auto& a : arrays) {
            out << a.name << " 1 " << a.values.size() << " double\n";
            for (const double x : a.values) {
                const int n = std::snprintf(line, sizeof line, "%.17g\n", x);
                out.write(line, n);
            }
        }
    }
    finish(out, path);
}

// --- PLY reading --------------------------------------------------------------------------

enum class PlyType { i8, u8, i16, u16, i32, u32, f32, f64 };

bool parse_ply_type(const std::string& s, PlyType& t) {
    if (s == "char" || s == "int8") t = PlyType::i8;
    else if (s == "uchar" || s == "uint8") t = PlyType::u8;
    else if (s == "short" || s == "int16") t = PlyType::i16;
    else if (s == "ushort" || s == "uint16") t = PlyType::u16;
    else if (s == "int" || s == "int32") t = PlyType::i32;
    else if (s == "uint" || s == "uint32") t = PlyType::u32;
    else if (s == "float" || s == "float32") t = PlyType::f32;
    else if (s == "double" || s == "float64") t = PlyType::f64;
    else return false;
    return true;
}

size_t type_size(PlyType t) {
    switch (t) {
        case PlyType::i8:
        case PlyType::u8: return 1;
        case PlyType::i16:
        case PlyType::u16: return 2;
        case PlyType::i32:
        case PlyType::u32:
        case PlyType::f32: return 4;
        default: return 8;
    }
}

struct PlyProperty {
    std::string name;
    bool is_list = false;
    PlyType count_type = PlyType::u8;
    PlyType type = PlyType::f64;
};

struct PlyElement {
    std::string name;
    int64_t count = 0;
    std::vector<PlyProperty> props;
};

// Sequential reader of binary PLY values with bounds checks.
class BinaryCursor {
public:
    BinaryCursor(const std::string& data, size_t pos, bool big_endian, const std::string& path)
        : data_(data), pos_(pos), big_(big_endian), path_(path) {}

    double read(PlyType t) {
        const size_t n = type_size(t);
        if (pos_ + n > data_.size()) throw engine::IoError(path_ + ": truncated PLY data");
        unsigned char b[8];
        std::memcpy(b, data_.data() + pos_, n);
        pos_ += n;
        if (big_) std::reverse(b, b + n);
        switch (t) {
            case PlyType::i8: return static_cast<double>(static_cast<int8_t>(b[0]));
            case PlyType::u8: return b[0];
            case PlyType::i16: return static_cast<double>(get<int16_t>(b));
            case PlyType::u16: return static_cast<double>(get<uint16_t>(b));
            case PlyType::i32: return static_cast<double>(get<int32_t>(b));
            case PlyType::u32: return static_cast<double>(get<uint32_t>(b));
            case PlyType::f32: return static_cast<double>(get<float>(b));
            default: return get<double>(b);
        }
    }

private:
    template <typename T>
    static T get(const unsigned char* b) {
        T v;
        std::memcpy(&v, b, sizeof(T));
        return v;
    }
    const std::string& data_;
    size_t pos_;
    bool big_;
    const std::string& path_;
};

// Sequential reader of ASCII PLY tokens.
class AsciiCursor {
public:
    AsciiCursor(const std::string& data, size_t pos, const std::string& path)
        : data_(data), pos_(pos), path_(path) {}

    double read(PlyType) {
        while (pos_ < data_.size() && std::isspace(static_cast<unsigned char>(data_[pos_]))) {
            ++pos_;
        }
        if (pos_ >= data_.size()) throw engine::IoError(path_ + ": truncated PLY data");
        double v = 0;
        const auto [ptr, ec] = std::from_chars(data_.data() + pos_, data_.data() + data_.size(), v);
        if (ec != std::errc()) throw engine::IoError(path_ + ": malformed number in PLY data");
        pos_ = static_cast<size_t>(ptr - data_.data());
        return v;
    }

private:
    const std::string& data_;
    size_t pos_;
    const std::string& path_;
};

int32_t to_index(double v, int64_t nv, const std::string& path) {
    if (!(v >= 0 && v < static_cast<double>(nv)) || v != static_cast<double>(static_cast<int64_t>(v))) {
        throw engine::IoError(path + ": face index out of range in mesh file");
    }
    return static_cast<int32_t>(v);
}

template <typename Cursor>
void read_ply_body(Cursor& cur, const std::vector<PlyElement>& elements, const std::string& path,
                   MeshData& mesh) {
    int64_t nv = 0;
    for (const auto& e : elements) {
        if (e.name == "vertex") nv = e.count;
    }
    for (const auto& e : elements) {
        int ix = -1, iy = -1, iz = -1, ifaces = -1;
        for (size_t p = 0; p < e.props.size(); ++p) {
            const auto& name = e.props[p].name;
            if (e.name == "vertex" && !e.props[p].is_list) {
                if (name == "x") ix = static_cast<int>(p);
                if (name == "y") iy = static_cast<int>(p);
                if (name == "z") iz = static_cast<int>(p);
            }
            if (e.name == "face" && e.props[p].is_list &&
                (name == "vertex_indices" || name == "vertex_index")) {
                ifaces = static_cast<int>(p);
            }
        }
        if (e.name == "vertex" && (ix < 0 || iy < 0 || iz < 0)) {
            throw engine::IoError(path + ": PLY vertex element without x, y, z");
        }
        if (e.name == "vertex") mesh.vertices.reserve(static_cast<size_t>(3 * e.count));
        std::vector<int32_t> poly;
        for (int64_t i = 0; i < e.count; ++i) {
            std::array<double, 3> xyz{};
            for (size_t p = 0; p < e.props.size(); ++p) {
                const auto& prop = e.props[p];
                if (prop.is_list) {
                    const double n = cur.read(prop.count_type);
                    if (!(n >= 0 && n < 1e6)) throw engine::IoError(path + ": bad PLY list size");
                    poly.clear();
                    for (int64_t k = 0; k < static_cast<int64_t>(n); ++k) {
                        const double v = cur.read(prop.type);
                        if (static_cast<int>(p) == ifaces) poly.push_back(to_index(v, nv, path));
                    }
                    if (static_cast<int>(p) == ifaces) {
                        if (poly.size() < 3) throw engine::IoError(path + ": PLY face with < 3 vertices");
                        for (size_t k = 1; k + 1 < poly.size(); ++k) {  // fan for polygons
                            mesh.triangles.insert(mesh.triangles.end(),
                                                  {poly[0], poly[k], poly[k + 1]});
                        }
                    }
                } else {
                    const double v = cur.read(prop.type);
                    if (static_cast<int>(p) == ix) xyz[0] = v;
                    if (static_cast<int>(p) == iy) xyz[1] = v;
                    if (static_cast<int>(p) == iz) xyz[2] = v;
                }
            }
            if (e.name == "vertex") mesh.vertices.insert(mesh.vertices.end(), xyz.begin(), xyz.end());
        }
    }
}

MeshData read_ply(const std::string& path, const std::string& data) {
    const size_t end = data.find("end_header");
    if (end == std::string::npos) throw engine::IoError(path + ": PLY header without end_header");
    size_t body = data.find('\n', end);
    if (body == std::string::npos) throw engine::IoError(path + ": truncated PLY header");
    ++body;
    std::istringstream header(data.substr(0, end));
    std::string format;
    std::vector<PlyElement> elements;
    for (std::string line; std::getline(header, line);) {
        std::istringstream ls(line);
        std::string word;
        ls >> word;
        if (word == "format") {
            ls >> format;
        } else if (word == "element") {
            PlyElement e;
            ls >> e.name >> e.count;
            if (!ls || e.count < 0) throw engine::IoError(path + ": malformed PLY element line");
            elements.push_back(e);
        } else if (word == "property") {
            if (elements.empty()) throw engine::IoError(path + ": PLY property before element");
            PlyProperty p;
            std::string t;
            ls >> t;
            if (t == "list") {
                std::string ct, it;
                ls >> ct >> it >> p.name;
                p.is_list = true;
                if (!parse_ply_type(ct, p.count_type) || !parse_ply_type(it, p.type)) {
                    throw engine::IoError(path + ": unknown PLY list type in '" + line + "'");
                }
            } else {
                ls >> p.name;
                if (!parse_ply_type(t, p.type)) {
                    throw engine::IoError(path + ": unknown PLY property type '" + t + "'");
                }
            }
            elements.back().props.push_back(p);
        }
    }
    MeshData mesh;
    if (format == "ascii") {
        AsciiCursor cur(data, body, path);
        read_ply_body(cur, elements, path, mesh);
    } else if (format == "binary_little_endian" || format == "binary_big_endian") {
        BinaryCursor cur(data, body, format == "binary_big_endian", path);
        read_ply_body(cur, elements, path, mesh);
    } else {
        throw engine::IoError(path + ": unknown PLY format '" + format + "'");
    }
    return mesh;
}

// --- OBJ reading --------------------------------------------------------------------------

MeshData read_obj(const std::string& path, const std::string& data) {
    MeshData mesh;
    std::vector<int64_t> poly;
    size_t pos = 0;
    int64_t line_no = 0;
    auto fail = [&](const char* why) {
        throw engine::IoError(path + ": line " + std::to_string(line_no) + ": " + why);
    };
    while (pos < data.size()) {
        size_t eol = data.find('\n', pos);
        if (eol == std::string::npos) eol = data.size();
        std::string_view line(data.data() + pos, eol - pos);
        pos = eol + 1;
        ++line_no;
        if (line.size() < 2) continue;
        const char* p = line.data();
        const char* e = line.data() + line.size();
        auto skip_ws = [&] {
            while (p < e && (*p == ' ' || *p == '\t' || *p == '\r')) ++p;
        };
        if (line[0] == 'v' && (line[1] == ' ' || line[1] == '\t')) {
            p += 1;
            for (int k = 0; k < 3; ++k) {
                skip_ws();
                double v = 0;
                const auto r = std::from_chars(p, e, v);
                if (r.ec != std::errc()) fail("malformed vertex");
                p = r.ptr;
                mesh.vertices.push_back(v);
            }
        } else if (line[0] == 'f' && (line[1] == ' ' || line[1] == '\t')) {
            p += 1;
            poly.clear();
            const auto nv = static_cast<int64_t>(mesh.vertices.size() / 3);
            for (;;) {
                skip_ws();
                if (p >= e) break;
                int64_t idx = 0;
                const auto r = std::from_chars(p, e, idx);
                if (r.ec != std::errc()) fail("malformed face");
                p = r.ptr;
                while (p < e && *p != ' ' && *p != '\t' && *p != '\r') ++p;  // skip /vt/vn
                const int64_t zero_based = idx > 0 ? idx - 1 : nv + idx;
                if (idx == 0 || zero_based < 0 || zero_based >= nv) fail("face index out of range");
                poly.push_back(zero_based);
            }
            if (poly.size() < 3) fail("face with fewer than 3 vertices");
            for (size_t k = 1; k + 1 < poly.size(); ++k) {
                mesh.triangles.insert(mesh.triangles.end(),
                                      {static_cast<int32_t>(poly[0]), static_cast<int32_t>(poly[k]),
                                       static_cast<int32_t>(poly[k + 1])});
            }
        }
    }
    return mesh;
}

// --- VTK reading ---------------------------------------------------------------------------

/// Whitespace-separated tokens of a legacy VTK file, with the line number for messages.
class VtkTokens {
public:
    VtkTokens(const std::string& data, size_t pos, const std::string& path)
        : data_(data), pos_(pos), path_(path) {}

    /// The next token; empty at the end of the file.
    std::string_view next() {
        while (pos_ < data_.size() && std::isspace(static_cast<unsigned char>(data_[pos_]))) ++pos_;
        const size_t begin = pos_;
        while (pos_ < data_.size() && !std::isspace(static_cast<unsigned char>(data_[pos_]))) ++pos_;
        return {data_.data() + begin, pos_ - begin};
    }

    template <typename T>
    T number(const char* what) {
        const std::string_view s = next();
        T v{};
        const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
        if (s.empty() || ec != std::errc() || ptr != s.data() + s.size())
            throw engine::IoError(path_ + ": malformed " + what + " in VTK data ('" +
                                  std::string(s.substr(0, 32)) + "')");
        return v;
    }

    /// Skips the rest of the current line.
    void skip_line() {
        const size_t eol = data_.find('\n', pos_);
        pos_ = eol == std::string::npos ? data_.size() : eol + 1;
    }

private:
    const std::string& data_;
    size_t pos_;
    const std::string& path_;
};

MeshData read_vtk(const std::string& path, const std::string& data) {
    // Header: version line, title line, ASCII | BINARY, DATASET POLYDATA.
    size_t pos = 0;
    std::string lines[3];
    for (auto& line : lines) {
        const size_t eol = data.find('\n', pos);
        if (eol == std::string::npos) throw engine::IoError(path + ": truncated VTK header");
        line = data.substr(pos, eol - pos);
        if (!line.empty() && line.back() == '\r') line.pop_back();
        pos = eol + 1;
    }
    if (lines[2] != "ASCII")
        throw engine::IoError(path + ": only ASCII legacy VTK is read (this file is '" +
                              lines[2].substr(0, 16) + "')");
    VtkTokens tok(data, pos, path);
    if (tok.next() != "DATASET" || tok.next() != "POLYDATA")
        throw engine::IoError(path + ": not a VTK POLYDATA dataset");
    MeshData mesh;
    int64_t points = -1;
    bool polygons = false;
    // One cell section: legacy "N SIZE" + N runs of "n i0 … i(n−1)", or 5.1's
    // "N+1 SIZE OFFSETS type … CONNECTIVITY type …"; `keep` adds its polygons as triangle fans.
    const auto cells = [&](const std::string& section, bool keep) {
        const auto n = tok.number<int64_t>("cell count");
        const auto size = tok.number<int64_t>("cell size");
        if (n < 0 || size < 0 || size > static_cast<int64_t>(data.size()))
            throw engine::IoError(path + ": bad " + section + " header");
        std::vector<int64_t> poly;
        const auto add = [&] {
            if (!keep) return;
            if (poly.size() < 3)
                throw engine::IoError(path + ": a " + section + " cell with fewer than 3 points");
            for (const int64_t i : poly)
                if (i < 0 || i >= points)
                    throw engine::IoError(path + ": " + section + " point index " +
                                          std::to_string(i) + " outside [0, " +
                                          std::to_string(points) + ")");
            for (size_t k = 1; k + 1 < poly.size(); ++k)
                mesh.triangles.insert(mesh.triangles.end(),
                                      {static_cast<int32_t>(poly[0]), static_cast<int32_t>(poly[k]),
                                       static_cast<int32_t>(poly[k + 1])});
        };
        if (n == 0) return;  // an empty legacy section (5.x always has ≥ 1 offset)
        std::string_view word = tok.next();
        if (word == "OFFSETS") {  // file version 5.x
            tok.next();  // the offsets' type
            std::vector<int64_t> offsets(static_cast<size_t>(n));
            for (auto& o : offsets) o = tok.number<int64_t>("cell offset");
            if (tok.next() != "CONNECTIVITY")
                throw engine::IoError(path + ": " + section + " without CONNECTIVITY");
            tok.next();
            for (size_t c = 0; c + 1 < offsets.size(); ++c) {
                const int64_t count = offsets[c + 1] - offsets[c];
                if (count < 0 || count > size)
                    throw engine::IoError(path + ": bad " + section + " offsets");
                poly.clear();
                for (int64_t k = 0; k < count; ++k) poly.push_back(tok.number<int64_t>("cell index"));
                add();
            }
            return;
        }
        // Legacy: `word` is the first cell's point count.
        for (int64_t c = 0; c < n; ++c) {
            std::string_view s = c == 0 ? word : tok.next();
            int64_t count = 0;
            const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), count);
            if (s.empty() || ec != std::errc() || count < 0 || count > size)
                throw engine::IoError(path + ": malformed " + section + " cell");
            poly.clear();
            for (int64_t k = 0; k < count; ++k) poly.push_back(tok.number<int64_t>("cell index"));
            add();
        }
    };
    for (std::string_view word = tok.next(); !word.empty(); word = tok.next()) {
        if (word == "POINTS") {
            points = tok.number<int64_t>("point count");
            const std::string_view type = tok.next();
            if (type != "float" && type != "double")
                throw engine::IoError(path + ": VTK POINTS of type '" + std::string(type) +
                                      "' (float or double expected)");
            if (points < 0 || points > static_cast<int64_t>(data.size()))
                throw engine::IoError(path + ": bad VTK point count");
            mesh.vertices.resize(static_cast<size_t>(3 * points));
            for (double& v : mesh.vertices) v = tok.number<double>("point coordinate");
        } else if (word == "POLYGONS" || word == "VERTICES" || word == "LINES") {
            if (points < 0) throw engine::IoError(path + ": VTK cells before POINTS");
            polygons = polygons || word == "POLYGONS";
            cells(std::string(word), word == "POLYGONS");
        } else if (word == "TRIANGLE_STRIPS") {
            throw engine::IoError(path + ": VTK TRIANGLE_STRIPS are not read (triangulate first)");
        } else if (word == "POINT_DATA" || word == "CELL_DATA") {
            break;  // attributes: not part of the mesh
        } else if (word == "METADATA" || word == "FIELD") {
            throw engine::IoError(path + ": VTK " + std::string(word) +
                                  " before the cells is not read");
        } else {
            throw engine::IoError(path + ": unexpected VTK keyword '" +
                                  std::string(word.substr(0, 32)) + "'");
        }
    }
    if (points < 0) throw engine::IoError(path + ": VTK PolyData without POINTS");
    if (!polygons) throw engine::IoError(path + ": VTK PolyData without POLYGONS");
    return mesh;
}

}  // namespace

void write_vtk_with_point_data(const std::string& path, std::span<const double> vertices,
                               std::span<const int32_t> triangles,
                               std::span<const PointArray> arrays) {
    write_vtk(path, vertices, triangles, arrays);
}

MeshFormat parse_mesh_format(const std::string& name) {
    std::string s = name;
    std::transform(s.begin(), s.end(), s.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    if (s == "ply") return MeshFormat::ply;
    if (s == "obj") return MeshFormat::obj;
    if (s == "vtk") return MeshFormat::vtk;
    throw engine::InvalidInput("unknown mesh format '" + name + "' (expected ply, obj or vtk)");
}

void write_mesh(const std::string& path, MeshFormat format, std::span<const double> vertices,
                std::span<const int32_t> triangles) {
    check_arrays(path, vertices, triangles);
    switch (format) {
        case MeshFormat::ply: write_ply(path, vertices, triangles); break;
        case MeshFormat::obj: write_obj(path, vertices, triangles); break;
        case MeshFormat::vtk: write_vtk(path, vertices, triangles); break;
    }
}

MeshData read_mesh(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw engine::IoError(path + ": cannot open");
    std::string data((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (in.bad()) throw engine::IoError(path + ": read error");
    if (data.rfind("ply", 0) == 0 && data.size() > 3 && (data[3] == '\n' || data[3] == '\r')) {
        return read_ply(path, data);
    }
    if (data.rfind("# vtk DataFile Version", 0) == 0) return read_vtk(path, data);
    std::string lower = path;
    std::transform(lower.begin(), lower.end(), lower.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    if (lower.size() >= 4 && lower.compare(lower.size() - 4, 4, ".ply") == 0) {
        throw engine::IoError(path + ": not a PLY file (no 'ply' magic)");
    }
    if (lower.size() >= 4 && lower.compare(lower.size() - 4, 4, ".vtk") == 0)
        throw engine::IoError(path + ": not a legacy VTK file (no '# vtk DataFile Version' line)");
    MeshData mesh = read_obj(path, data);
    if (mesh.vertices.empty()) throw engine::IoError(path + ": no vertices (not an OBJ mesh?)");
    return mesh;
}

void write_coefficients_csv(const std::string& path, std::span<const double> coefficients,
                            int32_t degree) {
    std::ofstream out(path);
    out << "l,m,x,y,z\n" << std::setprecision(17);
    for (int32_t l = 0; l <= degree; ++l)
        for (int32_t m = -l; m <= l; ++m) {
            const auto i = static_cast<size_t>(l * l + l + m);
            out << l << ',' << m << ',' << coefficients[3 * i] << ',' << coefficients[3 * i + 1]
                << ',' << coefficients[3 * i + 2] << '\n';
        }
    out.close();
    if (!out) throw engine::IoError(path + ": write failed");
}

}  // namespace voxsphere::io
