#include "io/mesh_io.h"

#include <gtest/gtest.h>

#include "tests/helpers.h"
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "engine/errors.h"

namespace fs = std::filesystem;
using voxsphere::engine::InvalidInput;
using voxsphere::engine::IoError;
using voxsphere::io::MeshData;
using voxsphere::io::MeshFormat;
using voxsphere::io::parse_mesh_format;
using voxsphere::io::read_mesh;
using voxsphere::io::write_mesh;

namespace {

fs::path temp_dir() { return voxsphere::testing::scratch_dir("mesh_io_test"); }

// Octahedron with coordinates that need all 17 digits (random perturbations, tiny values).
MeshData octahedron(uint32_t seed) {
    MeshData m;
    m.vertices = {1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1};
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (double& v : m.vertices) v = v * 123.456 + u(rng) * 1e-3 + u(rng) * 1e-12;
    m.vertices[0] = 1e-300;
    m.vertices[1] = -7.25e12;
    m.triangles = {0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5};
    return m;
}

void write_text(const fs::path& p, const std::string& s) {
    std::ofstream out(p, std::ios::binary);
    out << s;
}

template <typename E>
void expect_error(const std::function<void()>& f, const std::string& path) {
    try {
        f();
        ADD_FAILURE() << "no exception for " << path;
    } catch (const E& e) {
        EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    } catch (const std::exception& e) {
        ADD_FAILURE() << "wrong exception type: " << e.what();
    }
}

}  // namespace

TEST(MeshIoTest, ply_round_trip_is_exact) {
    const MeshData m = octahedron(1);
    const std::string p = (temp_dir() / "octa.ply").string();
    write_mesh(p, MeshFormat::ply, m.vertices, m.triangles);
    const MeshData back = read_mesh(p);
    EXPECT_EQ(back.vertices, m.vertices);  // bit-exact doubles
    EXPECT_EQ(back.triangles, m.triangles);
    // Binary layout: header + 6·24 bytes of vertices + 8·13 bytes of faces.
    std::ifstream in(p, std::ios::binary);
    const std::string bytes{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
    const size_t header = bytes.find("end_header\n") + 11;
    EXPECT_EQ(bytes.size() - header, 6u * 24 + 8u * 13);
    EXPECT_NE(bytes.find("format binary_little_endian 1.0"), std::string::npos);
    EXPECT_NE(bytes.find("property list uchar int vertex_indices"), std::string::npos);
}

TEST(MeshIoTest, obj_round_trip_within_1e15_relative) {
    const MeshData m = octahedron(2);
    const std::string p = (temp_dir() / "octa.obj").string();
    write_mesh(p, MeshFormat::obj, m.vertices, m.triangles);
    const MeshData back = read_mesh(p);
    ASSERT_EQ(back.vertices.size(), m.vertices.size());
    for (size_t i = 0; i < m.vertices.size(); ++i) {
        EXPECT_LE(std::abs(back.vertices[i] - m.vertices[i]), 1e-15 * std::abs(m.vertices[i]))
            << i;
    }
    EXPECT_EQ(back.triangles, m.triangles);
    std::ifstream in(p);
    std::string line;
    bool saw_one_based = false;
    while (std::getline(in, line)) saw_one_based |= line == "f 1 3 5";
    EXPECT_TRUE(saw_one_based);
}

TEST(MeshIoTest, reads_ascii_ply_with_extra_properties_and_quads) {
    const auto p = temp_dir() / "ascii.ply";
    write_text(p,
               "ply\nformat ascii 1.0\ncomment other tool\nelement vertex 4\n"
               "property float x\nproperty float y\nproperty float z\nproperty uchar red\n"
               "element face 1\nproperty list uchar int vertex_indices\n"
               "property float quality\nend_header\n"
               "0 0 0 255\n1 0 0 0\n1 1 0 0\n0 1 0.5 7\n4 0 1 2 3 0.25\n");
    const MeshData m = read_mesh(p.string());
    EXPECT_EQ(m.vertices, (std::vector<double>{0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0.5}));
    EXPECT_EQ(m.triangles, (std::vector<int32_t>{0, 1, 2, 0, 2, 3}));  // quad as a fan
}

TEST(MeshIoTest, reads_obj_with_slash_forms_and_negative_indices) {
    const auto p = temp_dir() / "slash.obj";
    write_text(p,
               "# comment\nmtllib x.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\n"
               "vn 0 0 1\ng group\nf 1/1/1 2/1/1 3/1/1\nf 1//1 3//1 4//1\nf -4 -2 -1\n");
    const MeshData m = read_mesh(p.string());
    EXPECT_EQ(m.vertices.size(), 12u);
    EXPECT_EQ(m.triangles, (std::vector<int32_t>{0, 1, 2, 0, 2, 3, 0, 2, 3}));
}

TEST(MeshIoTest, malformed_files_are_io_errors) {
    const auto missing = temp_dir() / "missing.ply";
    expect_error<IoError>([&] { (void)read_mesh(missing.string()); }, missing.string());
    const auto cut = temp_dir() / "cut.ply";
    {
        const MeshData m = octahedron(3);
        write_mesh(cut.string(), MeshFormat::ply, m.vertices, m.triangles);
        std::ifstream in(cut, std::ios::binary);
        std::string bytes{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
        write_text(cut, bytes.substr(0, bytes.size() - 20));
    }
    expect_error<IoError>([&] { (void)read_mesh(cut.string()); }, cut.string());
    const auto bad_index = temp_dir() / "bad.obj";
    write_text(bad_index, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n");
    expect_error<IoError>([&] { (void)read_mesh(bad_index.string()); }, bad_index.string());
    const auto not_ply = temp_dir() / "text.ply";
    write_text(not_ply, "hello\n");
    expect_error<IoError>([&] { (void)read_mesh(not_ply.string()); }, not_ply.string());
}

TEST(MeshIoTest, unwritable_path_is_io_error_naming_it) {
    const MeshData m = octahedron(4);
    for (const auto format : {MeshFormat::ply, MeshFormat::obj, MeshFormat::vtk}) {
        const std::string p = (temp_dir() / "no_such_dir" / "x.mesh").string();
        expect_error<IoError>([&] { write_mesh(p, format, m.vertices, m.triangles); }, p);
    }
    // /dev/full accepts the open but fails every write.
    if (fs::exists("/dev/full")) {
        expect_error<IoError>(
            [&] { write_mesh("/dev/full", MeshFormat::obj, m.vertices, m.triangles); },
            "/dev/full");
    }
}

TEST(MeshIoTest, bad_arrays_and_format_names_are_invalid_input) {
    const std::string p = (temp_dir() / "x.ply").string();
    const std::vector<double> v{0, 0, 0, 1, 0, 0, 0, 1, 0};
    expect_error<InvalidInput>([&] { write_mesh(p, MeshFormat::ply, v, std::vector<int32_t>{0, 1, 3}); },
                               p);
    expect_error<InvalidInput>(
        [&] { write_mesh(p, MeshFormat::ply, std::vector<double>{0, 0}, std::vector<int32_t>{}); }, p);
    EXPECT_EQ(parse_mesh_format("ply"), MeshFormat::ply);
    EXPECT_EQ(parse_mesh_format("OBJ"), MeshFormat::obj);
    EXPECT_EQ(parse_mesh_format("vtk"), MeshFormat::vtk);
    EXPECT_THROW((void)parse_mesh_format("stl"), InvalidInput);
}

TEST(MeshIoTest, vtk_round_trip_is_exact) {
    for (uint32_t seed : {5u, 6u}) {
        const MeshData m = octahedron(seed);
        const auto p = temp_dir() / ("octa" + std::to_string(seed) + ".vtk");
        write_mesh(p.string(), MeshFormat::vtk, m.vertices, m.triangles);
        const MeshData r = read_mesh(p.string());
        EXPECT_EQ(r.vertices, m.vertices);  // %.17g: every double back bit for bit
        EXPECT_EQ(r.triangles, m.triangles);
    }
}

TEST(MeshIoTest, reads_legacy_and_5_1_vtk_of_other_tools) {
    // Version 3.0 as SPHARM-PDM writes it (float points, several per line), with a VERTICES
    // section, an empty LINES section, a quad (a fan of two triangles) and point data after the
    // cells.
    const auto legacy = temp_dir() / "legacy.vtk";
    write_text(legacy,
               "# vtk DataFile Version 3.0\nvtk output\nASCII\nDATASET POLYDATA\n"
               "POINTS 5 float\n0 0 0 1 0 0 1 1 0\n0 1 0 0.5 0.5 1\n"
               "VERTICES 1 2\n1 4\nLINES 0 0\n"
               "POLYGONS 2 9\n4 0 1 2 3\n3 0 1 4\n"
               "POINT_DATA 5\nSCALARS s float\nLOOKUP_TABLE default\n1 2 3 4 5\n");
    const MeshData a = read_mesh(legacy.string());
    EXPECT_EQ(a.vertices.size(), 15u);
    EXPECT_DOUBLE_EQ(a.vertices[12], 0.5);
    EXPECT_EQ(a.triangles, (std::vector<int32_t>{0, 1, 2, 0, 2, 3, 0, 1, 4}));
    // Version 5.1 as VTK 9 writes it: OFFSETS and CONNECTIVITY.
    const auto modern = temp_dir() / "modern.vtk";
    write_text(modern,
               "# vtk DataFile Version 5.1\nvtk output\nASCII\nDATASET POLYDATA\n"
               "POINTS 4 double\n0 0 0 1 0 0 0 1 0 0 0 1\n"
               "POLYGONS 3 6\nOFFSETS vtktypeint64\n0 3 6\nCONNECTIVITY vtktypeint64\n"
               "0 2 1 0 1 3\n");
    const MeshData b = read_mesh(modern.string());
    EXPECT_EQ(b.vertices.size(), 12u);
    EXPECT_EQ(b.triangles, (std::vector<int32_t>{0, 2, 1, 0, 1, 3}));
}

TEST(MeshIoTest, malformed_vtk_files_are_io_errors_naming_the_file) {
    const std::string head = "# vtk DataFile Version 3.0\nx\nASCII\nDATASET POLYDATA\n";
    const std::pair<const char*, std::string> cases[] = {
        {"binary.vtk", "# vtk DataFile Version 3.0\nx\nBINARY\nDATASET POLYDATA\n"},
        {"grid.vtk", "# vtk DataFile Version 3.0\nx\nASCII\nDATASET STRUCTURED_POINTS\n"},
        {"range.vtk", head + "POINTS 3 float\n0 0 0 1 0 0 0 1 0\nPOLYGONS 1 4\n3 0 1 3\n"},
        {"cut.vtk", head + "POINTS 3 float\n0 0 0 1 0 0 0 1\n"},
        {"strips.vtk", head + "POINTS 3 float\n0 0 0 1 0 0 0 1 0\nTRIANGLE_STRIPS 1 4\n3 0 1 2\n"},
        {"nocells.vtk", head + "POINTS 3 float\n0 0 0 1 0 0 0 1 0\n"},
        {"word.vtk", head + "POINTS 3 float\n0 0 0 1 0 0 0 1 0\nPOLYGONS 1 4\n3 0 x 2\n"},
        {"nomagic.vtk", "hello\n"},
    };
    for (const auto& [name, text] : cases) {
        SCOPED_TRACE(name);
        const auto p = temp_dir() / name;
        write_text(p, text);
        expect_error<IoError>([&] { (void)read_mesh(p.string()); }, p.string());
    }
}

TEST(MeshIoTest, vtk_point_arrays_follow_the_mesh_and_it_still_reads_back) {
    const MeshData m = octahedron(5);
    const auto p = temp_dir() / "arrays.vtk";
    std::vector<double> a(6), b(6);
    for (int i = 0; i < 6; ++i) a[i] = 0.1 * i, b[i] = -1e-300 * i;
    const voxsphere::io::PointArray arrays[] = {{"_paraPhi", a}, {"second", b}};
    voxsphere::io::write_vtk_with_point_data(p.string(), m.vertices, m.triangles, arrays);
    const MeshData back = read_mesh(p.string());
    EXPECT_EQ(back.vertices, m.vertices);
    EXPECT_EQ(back.triangles, m.triangles);
    std::ifstream in(p);
    std::stringstream ss;
    ss << in.rdbuf();
    const std::string text = ss.str();
    EXPECT_NE(
        text.find("POINT_DATA 6\nFIELD FieldData 2\n_paraPhi 1 6 double\n0\n0.10000000000000001\n"),
        std::string::npos);
    EXPECT_NE(text.find("second 1 6 double\n-0\n-1e-300\n-2.0000000000000001e-300\n"), std::string::npos);
    const voxsphere::io::PointArray short_array[] = {{"x", {1.0, 2.0}}};
    expect_error<InvalidInput>(
        [&] {
            voxsphere::io::write_vtk_with_point_data(p.string(), m.vertices, m.triangles,
                                                     short_array);
        },
        p.string());
    const voxsphere::io::PointArray spaced[] = {{"a b", a}};
    expect_error<InvalidInput>(
        [&] {
            voxsphere::io::write_vtk_with_point_data(p.string(), m.vertices, m.triangles, spaced);
        },
        p.string());
}
