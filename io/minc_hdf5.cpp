// MINC2 reader on the HDF5 C API: the fallback for .mnc files that ITK's MINCImageIO (libminc)
// refuses. A MINC2 file is an HDF5 file with
//   /minc-2.0/image/0/image              the voxels; attribute `dimorder` ("zspace,yspace,xspace"
//                                        or any permutation; slowest first, as HDF5 stores it)
//                                        and `valid_range`
//   /minc-2.0/image/0/image-min|max      real-value range (voxel→real scaling), scalar here
//   /minc-2.0/dimensions/<dim>           attributes `step`, `start` (world coordinate of the
//                                        centre of voxel 0), `direction_cosines`, `length`
// World coordinates are MINC's (x left→right, y posterior→anterior, z inferior→superior: RAS).
#include "io/minc_hdf5.h"

#include <hdf5.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <optional>
#include <type_traits>
#include <utility>
#include <sstream>
#include <vector>

#include "io/mgh_reader.h"

namespace voxsphere::io::detail {

namespace {

// Silences HDF5's error printing for the scope (probing attributes that may be absent).
class QuietHdf5 {
public:
    QuietHdf5() {
        H5Eget_auto2(H5E_DEFAULT, &func_, &data_);
        H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    }
    ~QuietHdf5() { H5Eset_auto2(H5E_DEFAULT, func_, data_); }
    QuietHdf5(const QuietHdf5&) = delete;
    QuietHdf5& operator=(const QuietHdf5&) = delete;

private:
    H5E_auto2_t func_ = nullptr;
    void* data_ = nullptr;
};

// Owning hid_t with the matching close function.
class Hid {
public:
    Hid(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
    ~Hid() {
        if (id_ >= 0) close_(id_);
    }
    Hid(const Hid&) = delete;
    Hid& operator=(const Hid&) = delete;
    [[nodiscard]] hid_t get() const { return id_; }
    [[nodiscard]] bool ok() const { return id_ >= 0; }

private:
    hid_t id_;
    herr_t (*close_)(hid_t);
};

std::optional<std::string> string_attribute(hid_t obj, const char* name) {
    if (H5Aexists(obj, name) <= 0) return std::nullopt;
    const Hid attr(H5Aopen(obj, name, H5P_DEFAULT), H5Aclose);
    if (!attr.ok()) return std::nullopt;
    const Hid type(H5Aget_type(attr.get()), H5Tclose);
    if (H5Tget_class(type.get()) != H5T_STRING) return std::nullopt;
    if (H5Tis_variable_str(type.get()) > 0) {
        char* value = nullptr;
        const Hid mem(H5Tcopy(H5T_C_S1), H5Tclose);
        H5Tset_size(mem.get(), H5T_VARIABLE);
        if (H5Aread(attr.get(), mem.get(), &value) < 0 || value == nullptr) return std::nullopt;
        std::string s(value);
        H5free_memory(value);
        return s;
    }
    const size_t size = H5Tget_size(type.get());
    std::string s(size, '\0');
    if (H5Aread(attr.get(), type.get(), s.data()) < 0) return std::nullopt;
    s.resize(std::strlen(s.c_str()));
    return s;
}

std::optional<std::vector<double>> double_attribute(hid_t obj, const char* name) {
    if (H5Aexists(obj, name) <= 0) return std::nullopt;
    const Hid attr(H5Aopen(obj, name, H5P_DEFAULT), H5Aclose);
    if (!attr.ok()) return std::nullopt;
    const Hid type(H5Aget_type(attr.get()), H5Tclose);
    const H5T_class_t cls = H5Tget_class(type.get());
    if (cls != H5T_FLOAT && cls != H5T_INTEGER) return std::nullopt;
    const Hid space(H5Aget_space(attr.get()), H5Sclose);
    const hssize_t n = H5Sget_simple_extent_npoints(space.get());
    if (n <= 0) return std::nullopt;
    std::vector<double> v(static_cast<size_t>(n));
    if (H5Aread(attr.get(), H5T_NATIVE_DOUBLE, v.data()) < 0) return std::nullopt;
    return v;
}

std::optional<double> scalar_dataset(hid_t file, const char* name) {
    if (H5Lexists(file, name, H5P_DEFAULT) <= 0) return std::nullopt;
    const Hid ds(H5Dopen2(file, name, H5P_DEFAULT), H5Dclose);
    if (!ds.ok()) return std::nullopt;
    const Hid space(H5Dget_space(ds.get()), H5Sclose);
    if (H5Sget_simple_extent_npoints(space.get()) != 1) return std::nullopt;
    double v = 0;
    if (H5Dread(ds.get(), H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, &v) < 0) {
        return std::nullopt;
    }
    return v;
}

// Bytes of the image data read at a time: the labels are the image's one full-size array.
constexpr hsize_t kSlabBytes = hsize_t{16} << 20;

// Planes of the file's slowest dimension read at a time: whole chunks along it (each chunk is
// then decompressed once), at least 16 planes (whole cache lines of labels along x when x is
// the slowest dimension) and about kSlabBytes.
hsize_t slab_planes(hid_t ds, const std::array<hsize_t, 3>& d, size_t value_bytes) {
    hsize_t step = 1;
    const Hid plist(H5Dget_create_plist(ds), H5Pclose);
    if (plist.ok() && H5Pget_layout(plist.get()) == H5D_CHUNKED) {
        std::array<hsize_t, 3> chunk{};
        if (H5Pget_chunk(plist.get(), 3, chunk.data()) == 3 && chunk[0] > 0) step = chunk[0];
    }
    const hsize_t plane = std::max<hsize_t>(1, d[1] * d[2] * value_bytes);
    hsize_t planes = std::max<hsize_t>(16, kSlabBytes / plane);
    planes = (planes + step - 1) / step * step;
    return std::min(planes, d[0]);
}

// Calls put(value, i) for every voxel of a slab of the file-order volume (HDF5 dims d, last
// fastest; the slab holds planes [f0, f0 + planes) of dimension 0), i = the voxel's linear index
// in x, y, z order (x fastest): axis a of the output is file dimension fd[a]. Tiled over (x, z)
// so that both the strided reads and the writes stay in cache when the file has x slowest
// (dimorder xspace,...), a full 3D transpose.
template <typename T, typename Put>
void scatter_slab(const T* slab, hsize_t f0, hsize_t planes, const std::array<hsize_t, 3>& d,
                  const std::array<int, 3>& fd, Put&& put) {
    const std::array<size_t, 3> file_stride{static_cast<size_t>(d[1] * d[2]),
                                            static_cast<size_t>(d[2]), 1};
    std::array<size_t, 3> n{}, stride{}, lo{}, hi{};
    for (size_t a = 0; a < 3; ++a) {
        const auto f = static_cast<size_t>(fd[a]);
        n[a] = static_cast<size_t>(d[f]);
        stride[a] = file_stride[f];
        lo[a] = f == 0 ? static_cast<size_t>(f0) : 0;
        hi[a] = f == 0 ? static_cast<size_t>(f0 + planes) : n[a];
    }
    constexpr size_t tile = 32;
    for (size_t z0 = lo[2]; z0 < hi[2]; z0 += tile) {
        const size_t z1 = std::min(hi[2], z0 + tile);
        for (size_t y = lo[1]; y < hi[1]; ++y) {
            for (size_t x0 = lo[0]; x0 < hi[0]; x0 += tile) {
                const size_t x1 = std::min(hi[0], x0 + tile);
                for (size_t z = z0; z < z1; ++z) {
                    const T* row = slab + (z - lo[2]) * stride[2] + (y - lo[1]) * stride[1];
                    const size_t dst = (z * n[1] + y) * n[0];
                    for (size_t x = x0; x < x1; ++x) put(row[(x - lo[0]) * stride[0]], dst + x);
                }
            }
        }
    }
}

// Reads the image data slab by slab (slab_planes) straight into the labels `out` (x, y, z order),
// so that the labels are the only full-size array. The checks are those of to_labels on the
// whole volume, with the same message: the first offending voxel in x, y, z order is kept and
// reported once every slab is read.
template <typename T>
void read_convert(hid_t ds, hid_t mem_type, const std::array<hsize_t, 3>& d,
                  const std::array<int, 3>& fd, const engine::ImageFrame& frame,
                  const std::string& path, const std::optional<std::array<double, 4>>& scale,
                  std::vector<int32_t>& out) {
    out.assign(static_cast<size_t>(frame.voxel_count()), 0);
    const hsize_t planes = slab_planes(ds, d, sizeof(T));
    std::vector<T> slab(static_cast<size_t>(planes * d[1] * d[2]));
    const Hid file_space(H5Dget_space(ds), H5Sclose);
    // real = imin + (v − vmin)·(imax − imin)/(vmax − vmin). MINC tools store label volumes
    // quantized this way (e.g. labels 0..106 in bytes 0..255, the CoBrALab hippocampus model),
    // so the label is the real value rounded to the nearest integer, provided no two stored
    // values round to the same label.
    // Plain names, not a structured binding: clang 14 (the fuzz build) cannot capture those.
    const double vmin = scale ? (*scale)[0] : 0.0, vmax = scale ? (*scale)[1] : 1.0;
    const double imin = scale ? (*scale)[2] : 0.0, imax = scale ? (*scale)[3] : 1.0;
    const double f = (imax - imin) / (vmax - vmin);
    auto real = [&](double v) { return std::round(imin + (v - vmin) * f); };
    constexpr bool kSmallIntegers = sizeof(T) <= 2 && std::is_integral_v<T>;
    std::vector<uint8_t> present(scale && kSmallIntegers ? 65536 : 0, 0);
    size_t bad = out.size();  // the first voxel that is not a label, if any
    T bad_value{};
    double bad_real = 0.0;
    auto put_scaled = [&](T v, size_t i) {
        if constexpr (kSmallIntegers) present[static_cast<uint16_t>(v)] = 1;
        const double r = real(static_cast<double>(v));
        if (is_label_value(r)) {
            out[i] = static_cast<int32_t>(r);
        } else if (i < bad) {
            bad = i;
            bad_real = r;
        }
    };
    auto put = [&](T v, size_t i) {
        if (is_label_value(v)) {
            out[i] = static_cast<int32_t>(v);
        } else if (i < bad) {
            bad = i;
            bad_value = v;
        }
    };
    for (hsize_t f0 = 0; f0 < d[0]; f0 += planes) {
        const std::array<hsize_t, 3> start{f0, 0, 0};
        const std::array<hsize_t, 3> count{std::min(planes, d[0] - f0), d[1], d[2]};
        const Hid mem_space(H5Screate_simple(3, count.data(), nullptr), H5Sclose);
        if (H5Sselect_hyperslab(file_space.get(), H5S_SELECT_SET, start.data(), nullptr,
                                count.data(), nullptr) < 0 ||
            H5Dread(ds, mem_type, mem_space.get(), file_space.get(), H5P_DEFAULT,
                    slab.data()) < 0) {
            throw engine::IoError(path +
                                  ": cannot read the MINC image data (truncated or corrupt)");
        }
        if (scale)
            scatter_slab(slab.data(), f0, count[0], d, fd, put_scaled);
        else
            scatter_slab(slab.data(), f0, count[0], d, fd, put);
    }
    if constexpr (kSmallIntegers) {
        if (scale) {
            std::vector<std::pair<double, T>> used;
            for (size_t u = 0; u < present.size(); ++u) {
                if (present[u] != 0) {
                    const T v = static_cast<T>(static_cast<uint16_t>(u));
                    used.emplace_back(real(static_cast<double>(v)), v);
                }
            }
            std::sort(used.begin(), used.end());
            for (size_t k = 1; k < used.size(); ++k) {
                if (used[k].first == used[k - 1].first) {
                    std::ostringstream m;
                    m << path << ": MINC voxel values " << +used[k - 1].second << " and "
                      << +used[k].second << " both scale to " << used[k].first
                      << "; not a label image";
                    throw engine::InvalidInput(m.str());
                }
            }
        }
    }
    if (bad < out.size()) {
        if (scale) throw_not_label(bad_real, frame, path, static_cast<int64_t>(bad));
        throw_not_label(bad_value, frame, path, static_cast<int64_t>(bad));
    }
}

}  // namespace

bool is_hdf5_file(const std::string& path) {
    const QuietHdf5 quiet;
    return H5Fis_hdf5(path.c_str()) > 0;
}

engine::LabelImage read_minc_hdf5(const std::string& path, const ReadOptions& options) {
    const QuietHdf5 quiet;
    if (H5Fis_hdf5(path.c_str()) <= 0) {
        throw engine::IoError(path + ": not a MINC2 (HDF5) file");
    }
    const Hid file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
    if (!file.ok()) throw engine::IoError(path + ": cannot open the MINC2 (HDF5) file");
    const char* image_path = "/minc-2.0/image/0/image";
    if (H5Lexists(file.get(), "/minc-2.0", H5P_DEFAULT) <= 0 ||
        H5Lexists(file.get(), "/minc-2.0/image", H5P_DEFAULT) <= 0 ||
        H5Lexists(file.get(), "/minc-2.0/image/0", H5P_DEFAULT) <= 0 ||
        H5Lexists(file.get(), image_path, H5P_DEFAULT) <= 0) {
        throw engine::IoError(path + ": HDF5 file without /minc-2.0/image/0/image; not MINC2");
    }
    const Hid ds(H5Dopen2(file.get(), image_path, H5P_DEFAULT), H5Dclose);
    if (!ds.ok()) throw engine::IoError(path + ": cannot open /minc-2.0/image/0/image");
    const Hid space(H5Dget_space(ds.get()), H5Sclose);
    const int rank = H5Sget_simple_extent_ndims(space.get());
    if (rank != 3) {
        throw engine::InvalidInput(path + ": MINC image has " + std::to_string(rank) +
                                   " dimensions; expected a 3D label image");
    }
    std::array<hsize_t, 3> d{};
    H5Sget_simple_extent_dims(space.get(), d.data(), nullptr);

    std::vector<std::string> names;
    {
        const std::string order =
            string_attribute(ds.get(), "dimorder").value_or("zspace,yspace,xspace");
        std::stringstream ss(order);
        for (std::string item; std::getline(ss, item, ',');) names.push_back(item);
    }
    std::array<int, 3> fd{-1, -1, -1};  // file dimension of axis x, y, z
    if (names.size() == 3) {
        for (int k = 0; k < 3; ++k) {
            const auto& nm = names[static_cast<size_t>(k)];
            if (nm == "xspace") fd[0] = k;
            if (nm == "yspace") fd[1] = k;
            if (nm == "zspace") fd[2] = k;
        }
    }
    if (fd[0] < 0 || fd[1] < 0 || fd[2] < 0) {
        throw engine::InvalidInput(path + ": MINC dimorder is not a permutation of " +
                                   "xspace,yspace,zspace; expected a 3D spatial label image");
    }

    engine::LabelImage image;
    image.source = path;
    auto& fr = image.frame;
    std::array<double, 3> start{0, 0, 0};
    std::array<std::array<double, 3>, 3> cosines{{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
    std::array<double, 3> step{1, 1, 1};
    static constexpr std::array<const char*, 3> dim_paths{
        "/minc-2.0/dimensions/xspace", "/minc-2.0/dimensions/yspace",
        "/minc-2.0/dimensions/zspace"};
    for (size_t a = 0; a < 3; ++a) {
        fr.size[a] = static_cast<int64_t>(d[static_cast<size_t>(fd[a])]);
        if (H5Lexists(file.get(), "/minc-2.0/dimensions", H5P_DEFAULT) <= 0 ||
            H5Lexists(file.get(), dim_paths[a], H5P_DEFAULT) <= 0) {
            continue;  // MINC defaults: step 1, start 0, axis-aligned
        }
        const Hid dim(H5Oopen(file.get(), dim_paths[a], H5P_DEFAULT), H5Oclose);
        if (!dim.ok()) continue;
        if (auto v = double_attribute(dim.get(), "step"); v && v->size() == 1) step[a] = (*v)[0];
        if (auto v = double_attribute(dim.get(), "start"); v && v->size() == 1) {
            start[a] = (*v)[0];
        }
        if (auto v = double_attribute(dim.get(), "direction_cosines"); v && v->size() == 3) {
            cosines[a] = {(*v)[0], (*v)[1], (*v)[2]};
        }
    }
    for (size_t a = 0; a < 3; ++a) {
        // A negative step flips the axis: keep spacing positive, negate the direction column.
        fr.spacing[a] = std::abs(step[a]);
        const double sign = step[a] < 0 ? -1.0 : 1.0;
        for (size_t r = 0; r < 3; ++r) fr.direction[3 * r + a] = sign * cosines[a][r];
    }
    for (size_t r = 0; r < 3; ++r) {
        fr.origin[r] = start[0] * cosines[0][r] + start[1] * cosines[1][r] +
                       start[2] * cosines[2][r];
    }
    for (size_t r = 0; r < 2; ++r) {  // RAS → LPS (ITK's convention)
        fr.origin[r] = -fr.origin[r];
        for (size_t c = 0; c < 3; ++c) fr.direction[3 * r + c] = -fr.direction[3 * r + c];
    }
    if (std::isnan(step[0]) || std::isnan(step[1]) || std::isnan(step[2])) {
        fr.spacing = step;  // let check_frame name the NaN
    }
    check_frame(fr, path, options);

    // Voxel → real scaling; identity for label volumes (valid_range == [image-min, image-max]).
    std::optional<std::array<double, 4>> scale;
    const Hid type(H5Dget_type(ds.get()), H5Tclose);
    const H5T_class_t cls = H5Tget_class(type.get());
    if (cls != H5T_INTEGER && cls != H5T_FLOAT) {
        throw engine::InvalidInput(path + ": MINC image of a non-numeric voxel type");
    }
    const bool is_signed = cls == H5T_FLOAT || H5Tget_sign(type.get()) == H5T_SGN_2;
    const size_t type_size = H5Tget_size(type.get());
    if (cls == H5T_INTEGER) {
        const auto imin = scalar_dataset(file.get(), "/minc-2.0/image/0/image-min");
        const auto imax = scalar_dataset(file.get(), "/minc-2.0/image/0/image-max");
        const auto vr = double_attribute(ds.get(), "valid_range");
        if (imin && imax && vr && vr->size() == 2 && (*vr)[1] != (*vr)[0] &&
            ((*vr)[0] != *imin || (*vr)[1] != *imax)) {
            scale = std::array<double, 4>{(*vr)[0], (*vr)[1], *imin, *imax};
        }
    }
    const hid_t ds_id = ds.get();
    auto& out = image.labels;
    if (cls == H5T_FLOAT) {
        if (type_size == 4) {
            read_convert<float>(ds_id, H5T_NATIVE_FLOAT, d, fd, fr, path, scale, out);
        } else {
            read_convert<double>(ds_id, H5T_NATIVE_DOUBLE, d, fd, fr, path, scale, out);
        }
    } else if (type_size == 1) {
        if (is_signed) {
            read_convert<int8_t>(ds_id, H5T_NATIVE_INT8, d, fd, fr, path, scale, out);
        } else {
            read_convert<uint8_t>(ds_id, H5T_NATIVE_UINT8, d, fd, fr, path, scale, out);
        }
    } else if (type_size == 2) {
        if (is_signed) {
            read_convert<int16_t>(ds_id, H5T_NATIVE_INT16, d, fd, fr, path, scale, out);
        } else {
            read_convert<uint16_t>(ds_id, H5T_NATIVE_UINT16, d, fd, fr, path, scale, out);
        }
    } else if (type_size == 4) {
        if (is_signed) {
            read_convert<int32_t>(ds_id, H5T_NATIVE_INT32, d, fd, fr, path, scale, out);
        } else {
            read_convert<uint32_t>(ds_id, H5T_NATIVE_UINT32, d, fd, fr, path, scale, out);
        }
    } else if (is_signed) {
        read_convert<int64_t>(ds_id, H5T_NATIVE_INT64, d, fd, fr, path, scale, out);
    } else {
        read_convert<uint64_t>(ds_id, H5T_NATIVE_UINT64, d, fd, fr, path, scale, out);
    }
    return image;
}

}  // namespace voxsphere::io::detail
