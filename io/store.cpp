#include "io/store.h"

#include <hdf5.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <cerrno>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <functional>
#include <mutex>
#include <unordered_map>
#include <unordered_set>
#include <utility>

#include "engine/errors.h"

namespace voxsphere::io {

namespace {

namespace fs = std::filesystem;

constexpr const char* kFormatName = "voxsphere-store";
/// The format version that added the stretch columns and the held-back reconstruction errors.
constexpr int32_t kFidelityVersion = 10;
/// Target bytes per chunk of a ragged dataset. Every append is followed by a flush, which
/// recompresses the partial last chunk of each dataset: 256 KiB chunks cost ~20 ms of CPU per
/// small object, 64 KiB ~7 ms, while 16 KiB chunks slow down large objects (many small writes).
constexpr hsize_t kRaggedChunkBytes = 64 * 1024;
/// Index, timing and reconstruction columns are small and not compressed: each append flushes
/// every dataset's last chunk, and zlib's per-call set-up cost (not the bytes) dominated.
constexpr hsize_t kIndexChunkRows = 1024;
constexpr hsize_t kSmallChunkRows = 4096;
constexpr unsigned kDeflateLevel = 1;

// ---- errors --------------------------------------------------------------------------------

/// HDF5 prints its error stack unless told not to, per thread in a thread-safe build: every
/// thread that calls HDF5 (TBB's writer node runs on any worker) turns the printing off once.
void silence_hdf5() {
    // No clean-up of HDF5 at exit: after a failed close (disk full) HDF5 1.10 keeps the broken
    // file in its tables and its atexit handler crashed closing it. Every store file is closed
    // by its owner (RAII) before exit anyway. Must precede HDF5's initialization to work.
    static std::once_flag once;
    std::call_once(once, [] { H5dont_atexit(); });
    thread_local bool silenced = false;
    if (!silenced) {
        H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
        silenced = true;
    }
}

struct ErrorInfo {
    std::string innermost;
    bool disk_full = false;
};

herr_t walk_error(unsigned n, const H5E_error2_t* err, void* data) {
    auto* info = static_cast<ErrorInfo*>(data);
    const char* desc = (err != nullptr && err->desc != nullptr) ? err->desc : "";
    if (n == 0) info->innermost = desc;
    if (std::strstr(desc, "errno = 28") != nullptr ||
        std::strstr(desc, "No space left") != nullptr) {
        info->disk_full = true;
    }
    return 0;
}

/// The innermost message of HDF5's error stack (then cleared); system errors are reduced to
/// their strerror text ("... errno = 20, error message = 'Not a directory', ...").
ErrorInfo take_error() {
    ErrorInfo info;
    H5Ewalk2(H5E_DEFAULT, H5E_WALK_UPWARD, walk_error, &info);
    H5Eclear2(H5E_DEFAULT);
    const std::string key = "error message = '";
    if (const auto p = info.innermost.find(key); p != std::string::npos) {
        const auto b = p + key.size();
        const auto e = info.innermost.find('\'', b);
        info.innermost = info.innermost.substr(b, e == std::string::npos ? e : e - b);
    }
    return info;
}

/// Store path + HDF5 call wrapper: every failure becomes one IoError line
/// "<path>: <object>: <action> failed: <reason>".
struct Ctx {
    std::string path;

    [[noreturn]] void fail(const std::string& object, const std::string& action,
                           int saved_errno) const {
        const ErrorInfo info = take_error();
        std::string msg = path + ": ";
        if (!object.empty()) msg += object + ": ";
        if (saved_errno == ENOSPC || info.disk_full) {
            msg += "write failed (disk full?)";
        } else {
            msg += action + " failed";
        }
        if (!info.innermost.empty()) {
            msg += ": " + info.innermost;
        } else if (saved_errno != 0) {
            msg += std::string(": ") + std::strerror(saved_errno);
        }
        throw engine::IoError(msg);
    }

    template <class F>
    auto call(F&& f, const std::string& object, const std::string& action) const {
        errno = 0;
        auto r = f();
        const int saved = errno;
        if (r < 0) fail(object, action, saved);
        return r;
    }
};

// ---- RAII for hid_t ------------------------------------------------------------------------

class Hid {
public:
    using Closer = herr_t (*)(hid_t);
    Hid() = default;
    Hid(hid_t id, Closer closer) : id_(id), closer_(closer) {}
    ~Hid() { reset(); }
    Hid(Hid&& other) noexcept
        : id_(std::exchange(other.id_, H5I_INVALID_HID)), closer_(other.closer_) {}
    Hid& operator=(Hid&& other) noexcept {
        if (this != &other) {
            reset();
            id_ = std::exchange(other.id_, H5I_INVALID_HID);
            closer_ = other.closer_;
        }
        return *this;
    }
    Hid(const Hid&) = delete;
    Hid& operator=(const Hid&) = delete;

    [[nodiscard]] hid_t get() const { return id_; }
    [[nodiscard]] bool valid() const { return id_ >= 0; }
    void reset() { (void)close(); }
    /// Closes now and returns the closer's status (for checked closes of files).
    herr_t close() {
        herr_t r = 0;
        if (id_ >= 0 && closer_ != nullptr) r = closer_(id_);
        id_ = H5I_INVALID_HID;
        return r;
    }

private:
    hid_t id_ = H5I_INVALID_HID;
    Closer closer_ = nullptr;
};

Hid checked(const Ctx& ctx, hid_t id, Hid::Closer closer, const std::string& object,
            const std::string& action) {
    const int saved = errno;
    if (id < 0) ctx.fail(object, action, saved);
    return {id, closer};
}

Hid vlen_string_type() {
    const hid_t t = H5Tcopy(H5T_C_S1);
    if (t < 0) throw engine::IoError("HDF5: cannot create the string type");
    H5Tset_size(t, H5T_VARIABLE);
    H5Tset_cset(t, H5T_CSET_UTF8);
    return {t, H5Tclose};
}

template <class T>
hid_t native_type();
template <>
hid_t native_type<double>() { return H5T_NATIVE_DOUBLE; }
template <>
hid_t native_type<int64_t>() { return H5T_NATIVE_INT64; }
template <>
hid_t native_type<int32_t>() { return H5T_NATIVE_INT32; }
template <>
hid_t native_type<int8_t>() { return H5T_NATIVE_INT8; }
template <>
hid_t native_type<uint8_t>() { return H5T_NATIVE_UINT8; }

template <class T>
hid_t file_type();
template <>
hid_t file_type<double>() { return H5T_IEEE_F64LE; }
template <>
hid_t file_type<int64_t>() { return H5T_STD_I64LE; }
template <>
hid_t file_type<int32_t>() { return H5T_STD_I32LE; }
template <>
hid_t file_type<int8_t>() { return H5T_STD_I8LE; }

/// In-memory type of a column: bools are stored as int8.
template <class T>
using Stored = std::conditional_t<std::is_same_v<T, bool>, int8_t, T>;

// ---- lists in text columns ("281,281") -----------------------------------------------------

template <class T>
std::string join_list(const std::vector<T>& values) {
    std::string out;
    for (const T& v : values) {
        if (!out.empty()) out += ',';
        if constexpr (std::is_floating_point_v<T>) {
            char buffer[32];
            std::snprintf(buffer, sizeof buffer, "%.6g", v);
            out += buffer;
        } else {
            out += std::to_string(v);
        }
    }
    return out;
}

template <class T>
std::vector<T> split_list(const std::string& text) {
    std::vector<T> out;
    for (size_t p = 0; p < text.size();) {
        size_t end = text.find(',', p);
        if (end == std::string::npos) end = text.size();
        const std::string item = text.substr(p, end - p);
        if constexpr (std::is_floating_point_v<T>)
            out.push_back(static_cast<T>(std::strtod(item.c_str(), nullptr)));
        else
            out.push_back(static_cast<T>(std::stoll(item)));
        p = end + 1;
    }
    return out;
}

// ---- index schema --------------------------------------------------------------------------

template <class T>
struct Column {
    const char* name;
    hsize_t width;
    std::function<T*(IndexRow&)> at;
    int32_t since = 0;  ///< format version that added it: absent (left NaN/0) in older stores
};

struct Schema {
    std::vector<Column<std::string>> str;
    std::vector<Column<int64_t>> i64;
    std::vector<Column<int32_t>> i32;
    std::vector<Column<double>> f64;
    std::vector<Column<bool>> flag;
};

#define VS_COL(name, expr) {name, 1, [](IndexRow& r) { return &r.expr; }}
#define VS_ARR(name, n, expr) {name, n, [](IndexRow& r) { return r.expr.data(); }}
#define VS_COL_SINCE(name, expr, version) {name, 1, [](IndexRow& r) { return &r.expr; }, version}

const Schema& schema() {
    static const Schema s{
        {VS_COL("id", id), VS_COL("source", source), VS_COL("status", status),
         VS_COL("reason", reason), VS_COL("failed_stage", failed_stage),
         VS_COL("method", method), VS_COL("latitude_solver", latitude_report.solver),
         VS_COL("longitude_solver", longitude_report.solver),
         VS_COL("optimize_objective", optimize.objective),
         VS_COL("optimize_variables", optimize.variables),
         VS_COL("optimize_solver", optimize.solver),
         VS_COL("optimize_termination", optimize.termination),
         VS_COL("cluster_method", clusters.method), VS_COL("cluster_sizes", cluster_sizes),
         VS_COL("method_reason", method_reason),
         VS_COL("hierarchy_vertices", hierarchy_vertices),
         VS_COL("hierarchy_flips_inserted", hierarchy_flips_inserted),
         VS_COL("hierarchy_flips", hierarchy_flips),
         VS_COL("hierarchy_area_distortion", hierarchy_area_distortion),
         VS_COL("hierarchy_iterations", hierarchy_iterations),
         VS_COL("hierarchy_seconds", hierarchy_seconds), VS_COL("repair_mode", repair.mode),
         // run provenance (issue #8)
         VS_COL("metadata", metadata), VS_COL("host", host)},
        {VS_COL("label", label), VS_COL("vertices", vertices), VS_COL("triangles", triangles),
         VS_COL("vertex_offset", vertex_offset), VS_COL("triangle_offset", triangle_offset),
         VS_COL("coefficient_offset", coefficient_offset),
         VS_COL("coefficient_count", coefficient_count),
         VS_COL("lattice_offset", lattice_offset), VS_COL("lattice_count", lattice_count),
         VS_COL("quad_offset", quad_offset), VS_COL("quads", quads),
         VS_COL("ring_offsets_offset", ring_offsets_offset),
         VS_COL("ring_offsets_count", ring_offsets_count), VS_COL("ring_offset", ring_offset),
         VS_COL("ring_count", ring_count), VS_COL("ring_edge_offset", ring_edge_offset),
         VS_COL("ring_edge_count", ring_edge_count),
         VS_COL("midpoint_vertices", midpoint_vertices), VS_COL("sphere_offset", sphere_offset),
         VS_COL("sphere_count", sphere_count), VS_COL("theta_offset", theta_offset),
         VS_COL("theta_count", theta_count), VS_COL("phi_offset", phi_offset),
         VS_COL("phi_count", phi_count), VS_COL("timing_offset", timing_offset),
         VS_COL("timing_count", timing_count), VS_COL("recon_offset", recon_offset),
         VS_COL("recon_count", recon_count), VS_COL("split_vertices", split_vertices),
         VS_COL("normalized_offset", normalized_offset),
         VS_COL("normalized_count", normalized_count),
         VS_COL("flips", metrics.flips), VS_COL("extract_input_voxels", extract.input_voxels),
         VS_COL("extract_components", extract.components),
         VS_COL("extract_removed_voxels", extract.removed_voxels),
         VS_COL("extract_cavities", extract.cavities),
         VS_COL("extract_filled_voxels", extract.filled_voxels),
         VS_COL("extract_object_voxels", extract.object_voxels),
         VS_COL("optimize_evaluations", optimize.evaluations),
         VS_COL_SINCE("optimize_cg_iterations", optimize.cg_iterations, kFidelityVersion),
         VS_COL("initial_flips", optimize.before.flips),
         VS_COL("cluster_flips_before", clusters.flips_before),
         VS_COL("cluster_flips_after", clusters.flips_after),
         VS_COL("cluster_reembedded", clusters.reembedded),
         VS_COL("cluster_relaxed", clusters.relaxed),
         VS_ARR("image_size", 3, frame.size),
         VS_COL("kernel_voxels", kernel.voxels),
         VS_COL("kernel_boundary_voxels", kernel.boundary_voxels),
         VS_COL("kernel_half_spaces", kernel.half_spaces),
         VS_COL("kernel_early_removed", kernel.early_removed),
         VS_COL("kernel_applied", kernel.applied), VS_COL("radial_flips", kernel.radial_flips),
         VS_COL("radial_repaired_vertices", kernel.repaired_vertices),
         VS_COL("kernel_run_offset", kernel_run_offset),
         VS_COL("kernel_run_count", kernel_run_count),
         // topology repair (issue #9)
         VS_COL("repair_euler_before", repair.euler_before),
         VS_COL("repair_components_before", repair.components_before),
         VS_COL("repair_handles_before", repair.handles_before),
         VS_COL("repair_cavities_before", repair.cavities_before),
         VS_COL("repair_voxels_before", repair.voxels_before),
         VS_COL("repair_voxels_added", repair.voxels_added),
         VS_COL("repair_voxels_removed", repair.voxels_removed),
         VS_COL("repair_pieces", repair.pieces),
         VS_COL("repair_pinches_left", repair.pinches_left),
         VS_COL("repair_change_offset", repair_change_offset),
         VS_COL("repair_change_count", repair_change_count),
         VS_COL("repair_run_offset", repair_run_offset),
         VS_COL("repair_run_count", repair_run_count)},
        {VS_COL("sh_degree", sh_degree), VS_COL("north", north), VS_COL("south", south),
         VS_COL("latitude_iterations", latitude_report.iterations),
         VS_COL("longitude_iterations", longitude_report.iterations),
         VS_COL("optimize_iterations", optimize.iterations),
         VS_COL("optimize_free_iterations", optimize.free_iterations),
         VS_COL("optimize_untangle_iterations", optimize.untangle_iterations),
         VS_COL("optimize_area_bound_iterations", optimize.area_bound_iterations),
         VS_COL("clusters", clusters.clusters), VS_COL("clusters_after", clusters.clusters_after),
         VS_COL("cluster_rounds", clusters.rounds),
         VS_COL("cluster_transforms", clusters.transforms),
         VS_COL("cluster_rejected", clusters.rejected),
         VS_COL("cluster_resolved", clusters.resolved),
         VS_COL("hierarchy_levels", hierarchy.levels),
         VS_COL("hierarchy_cluster_vertices", hierarchy.cluster_vertices),
         VS_COL("hierarchy_clusters_left", hierarchy.clusters_left),
         VS_COL("hierarchy_refused", hierarchy.refused), VS_COL("rank", rank)},
        {VS_COL("area_distortion", metrics.area_distortion),
         VS_COL("area_ratio_min", metrics.area_ratio_min),
         VS_COL("area_ratio_max", metrics.area_ratio_max),
         VS_COL("area_ratio_outside", metrics.area_ratio_outside),
         VS_COL("length_distortion", metrics.length_distortion),
         VS_COL("spherical_area_sum", metrics.spherical_area_sum),
         VS_COL("surface_area", metrics.surface_area),
         VS_COL_SINCE("stretch_l2", metrics.stretch_l2, kFidelityVersion),
         VS_COL_SINCE("stretch_linf", metrics.stretch_linf, kFidelityVersion),
         VS_COL("voxel_volume", extract.voxel_volume), VS_COL("total_seconds", total_seconds),
         VS_COL("latitude_residual", latitude_report.residual),
         VS_COL("longitude_residual", longitude_report.residual),
         VS_COL("optimize_objective_before", optimize.objective_before),
         VS_COL("optimize_objective_after", optimize.objective_after),
         VS_COL("optimize_seconds", optimize.seconds),
         VS_COL("initial_area_distortion", optimize.before.area_distortion),
         VS_COL("initial_area_ratio_min", optimize.before.area_ratio_min),
         VS_COL("initial_area_ratio_max", optimize.before.area_ratio_max),
         VS_COL("initial_length_distortion", optimize.before.length_distortion),
         VS_COL("cluster_uniform_edge_length", clusters.uniform_edge_length),
         VS_COL("cluster_edge_length", clusters.cluster_edge_length),
         VS_COL("cluster_area_ratio_min_before", clusters.area_ratio_min_before),
         VS_COL("cluster_area_ratio_min_after", clusters.area_ratio_min_after),
         VS_COL("cluster_area_ratio_max_before", clusters.area_ratio_max_before),
         VS_COL("cluster_area_ratio_max_after", clusters.area_ratio_max_after),
         VS_COL("hierarchy_build_seconds", hierarchy.build_seconds),
         VS_ARR("spacing", 3, frame.spacing), VS_ARR("origin", 3, frame.origin),
         VS_ARR("direction", 9, frame.direction),
         VS_ARR("normalize_translation", 3, normalize_translation),
         VS_ARR("normalize_rotation", 9, normalize_rotation),
         VS_ARR("normalize_parameter_rotation", 9, normalize_parameter_rotation),
         VS_ARR("ellipsoid_axes", 3, ellipsoid_axes), VS_COL("shape_scale", shape_scale),
         VS_ARR("kernel_centre_index", 3, kernel.centre_index),
         VS_ARR("kernel_centre", 3, kernel.centre),
         VS_COL("repair_dice", repair.dice),
         VS_COL("repair_changed_fraction", repair.changed_fraction),
         VS_COL("repair_seconds", repair.seconds)},
        {VS_COL("latitude_converged", latitude_report.converged),
         VS_COL("longitude_converged", longitude_report.converged),
         VS_COL("optimized", optimize.ran), VS_COL("clusters_ran", clusters.ran),
         VS_COL("hierarchy_ran", hierarchy.ran),
         VS_COL("kernel_computed", kernel.computed), VS_COL("star_shaped", kernel.star_shaped),
         VS_COL("repair_ran", repair.ran), VS_COL("repair_repaired", repair.repaired)},
    };
    return s;
}

#undef VS_COL
#undef VS_ARR
#undef VS_COL_SINCE

// ---- ragged datasets -----------------------------------------------------------------------

/// The ragged datasets (name, element type, width). Order = append order of one object.
enum Ragged : int {
    kVertices,
    kLattice,
    kTriangles,
    kQuads,
    kRingOffsets,
    kRing,
    kRingEdge,
    kSphere,
    kTheta,
    kPhi,
    kCoefficients,
    kTimingSeconds,
    kTimingRecordBytes,
    kTimingPeakRss,
    kReconDegree,
    kReconRms,
    kReconMax,
    kReconRmsVoxels,
    kReconMaxVoxels,
    kReconVolume,
    kReconVolumeRel,
    kReconMeshVolume,
    kReconMeshArea,
    kReconMeshVolumeRel,
    kReconHeldbackRms,  ///< … kReconHeldbackMaxVoxels: from kFidelityVersion on
    kReconHeldbackMax,
    kReconHeldbackRmsVoxels,
    kReconHeldbackMaxVoxels,
    kNormalizedCoefficients,
    kKernelRuns,
    kRepairChanges,
    kRepairRuns,
    kRaggedCount
};

enum class Kind { f64, i64, i32, u8 };

struct RaggedSpec {
    const char* name;
    Kind kind;
    hsize_t width;
    bool compress;  ///< per-vertex/-triangle arrays; per-object tables are too small
};

constexpr RaggedSpec kRaggedSpecs[kRaggedCount] = {
    {"/surface/vertices", Kind::f64, 3, true},
    {"/surface/lattice", Kind::i32, 3, true},
    {"/surface/triangles", Kind::i32, 3, true},
    {"/surface/quads", Kind::i32, 4, true},
    {"/surface/ring_offsets", Kind::i32, 1, true},
    {"/surface/ring", Kind::i32, 1, true},
    {"/surface/ring_edge", Kind::u8, 1, true},
    {"/sphere/points", Kind::f64, 3, true},
    {"/sphere/theta", Kind::f64, 1, true},
    {"/sphere/phi", Kind::f64, 1, true},
    {"/sh/coefficients", Kind::f64, 3, true},
    {"/timings/seconds", Kind::f64, 1, false},
    {"/timings/record_bytes", Kind::i64, 1, false},
    {"/timings/peak_rss_bytes", Kind::i64, 1, false},
    {"/reconstruction/degree", Kind::i32, 1, false},
    {"/reconstruction/rms", Kind::f64, 1, false},
    {"/reconstruction/max", Kind::f64, 1, false},
    {"/reconstruction/rms_voxels", Kind::f64, 1, false},
    {"/reconstruction/max_voxels", Kind::f64, 1, false},
    {"/reconstruction/volume", Kind::f64, 1, false},
    {"/reconstruction/volume_rel_error", Kind::f64, 1, false},
    {"/reconstruction/mesh_volume", Kind::f64, 1, false},
    {"/reconstruction/mesh_area", Kind::f64, 1, false},
    {"/reconstruction/mesh_volume_rel_error", Kind::f64, 1, false},
    {"/reconstruction/heldback_rms", Kind::f64, 1, false},
    {"/reconstruction/heldback_max", Kind::f64, 1, false},
    {"/reconstruction/heldback_rms_voxels", Kind::f64, 1, false},
    {"/reconstruction/heldback_max_voxels", Kind::f64, 1, false},
    {"/sh/normalized_coefficients", Kind::f64, 3, true},
    {"/kernel/runs", Kind::i32, 4, true},
    {"/repair/changes", Kind::i32, 4, true},
    {"/repair/runs", Kind::i32, 4, true},
};
constexpr const char* kDescriptorMatrix = "/descriptors/matrix";
/// Descriptor matrix chunks: ~256 KiB (the query streams whole chunks), uncompressed (search
/// speed; float descriptors compress poorly anyway).
constexpr hsize_t kDescriptorChunkBytes = 256 * 1024;
hsize_t descriptor_chunk_rows(hsize_t dimension) {
    return std::clamp<hsize_t>(kDescriptorChunkBytes / (4 * dimension), 64, 65536);
}
constexpr const char* kTimingStage = "/timings/stage";

hid_t kind_native(Kind k) {
    switch (k) {
        case Kind::f64: return H5T_NATIVE_DOUBLE;
        case Kind::i64: return H5T_NATIVE_INT64;
        case Kind::i32: return H5T_NATIVE_INT32;
        case Kind::u8: return H5T_NATIVE_UINT8;
    }
    return H5T_NATIVE_DOUBLE;
}
hid_t kind_file(Kind k) {
    switch (k) {
        case Kind::f64: return H5T_IEEE_F64LE;
        case Kind::i64: return H5T_STD_I64LE;
        case Kind::i32: return H5T_STD_I32LE;
        case Kind::u8: return H5T_STD_U8LE;
    }
    return H5T_IEEE_F64LE;
}
hsize_t kind_size(Kind k) {
    switch (k) {
        case Kind::u8: return 1;
        case Kind::i32: return 4;
        case Kind::f64:
        case Kind::i64: return 8;
    }
    return 8;
}

// ---- dataset helpers -----------------------------------------------------------------------

/// An extendible dataset being appended to (rank 1 if width == 1, else rank 2).
struct Appendable {
    std::string name;
    Hid ds;
    hid_t mem_type = H5I_INVALID_HID;
    hsize_t width = 1;
    hsize_t rows = 0;
};

int rank_of(hsize_t width) { return width == 1 ? 1 : 2; }

Appendable create_appendable(const Ctx& ctx, hid_t file, const std::string& name,
                             hid_t file_type_id, hid_t mem_type, hsize_t width,
                             hsize_t chunk_rows, bool compress) {
    const int rank = rank_of(width);
    const hsize_t dims[2] = {0, width};
    const hsize_t maxdims[2] = {H5S_UNLIMITED, width};
    const hsize_t chunk[2] = {chunk_rows, width};
    Hid space = checked(ctx, H5Screate_simple(rank, dims, maxdims), H5Sclose, name, "create");
    Hid dcpl = checked(ctx, H5Pcreate(H5P_DATASET_CREATE), H5Pclose, name, "create");
    ctx.call([&] { return H5Pset_chunk(dcpl.get(), rank, chunk); }, name, "create");
    if (compress) {
        ctx.call([&] { return H5Pset_shuffle(dcpl.get()); }, name, "create");
        ctx.call([&] { return H5Pset_deflate(dcpl.get(), kDeflateLevel); }, name, "create");
    }
    Hid lcpl = checked(ctx, H5Pcreate(H5P_LINK_CREATE), H5Pclose, name, "create");
    ctx.call([&] { return H5Pset_create_intermediate_group(lcpl.get(), 1); }, name, "create");
    Appendable a;
    a.name = name;
    a.ds = checked(ctx,
                   H5Dcreate2(file, name.c_str(), file_type_id, space.get(), lcpl.get(),
                              dcpl.get(), H5P_DEFAULT),
                   H5Dclose, name, "create");
    a.mem_type = mem_type;
    a.width = width;
    return a;
}

/// Transfer properties for appends: HDF5's default 1 MiB type-conversion buffers are calloc'ed
/// on every converting write (vlen strings), which dominated small appends; rows are few.
Hid small_buffer_dxpl(const Ctx& ctx) {
    Hid p = checked(ctx, H5Pcreate(H5P_DATASET_XFER), H5Pclose, "", "create");
    ctx.call([&] { return H5Pset_buffer(p.get(), 64 * 1024, nullptr, nullptr); }, "", "create");
    return p;
}

void append_rows(const Ctx& ctx, hid_t dxpl, Appendable& a, const void* data, hsize_t n) {
    if (n == 0) return;
    const int rank = rank_of(a.width);
    const hsize_t new_dims[2] = {a.rows + n, a.width};
    ctx.call([&] { return H5Dset_extent(a.ds.get(), new_dims); }, a.name, "extend");
    Hid fspace = checked(ctx, H5Dget_space(a.ds.get()), H5Sclose, a.name, "extend");
    const hsize_t start[2] = {a.rows, 0};
    const hsize_t count[2] = {n, a.width};
    ctx.call([&] {
        return H5Sselect_hyperslab(fspace.get(), H5S_SELECT_SET, start, nullptr, count, nullptr);
    }, a.name, "select");
    Hid mspace = checked(ctx, H5Screate_simple(rank, count, nullptr), H5Sclose, a.name, "write");
    ctx.call([&] {
        return H5Dwrite(a.ds.get(), a.mem_type, mspace.get(), fspace.get(), dxpl, data);
    }, a.name, "write");
    a.rows += n;
}

void write_string_attr(const Ctx& ctx, hid_t obj, const char* name, const std::string& value) {
    const std::string what = std::string("attribute ") + name;
    Hid type = vlen_string_type();
    Hid space = checked(ctx, H5Screate(H5S_SCALAR), H5Sclose, what, "write");
    Hid attr = checked(ctx, H5Acreate2(obj, name, type.get(), space.get(), H5P_DEFAULT,
                                       H5P_DEFAULT),
                       H5Aclose, what, "write");
    const char* p = value.c_str();
    ctx.call([&] { return H5Awrite(attr.get(), type.get(), &p); }, what, "write");
}

void write_int_attr(const Ctx& ctx, hid_t obj, const char* name, int32_t value) {
    const std::string what = std::string("attribute ") + name;
    Hid space = checked(ctx, H5Screate(H5S_SCALAR), H5Sclose, what, "write");
    Hid attr = checked(ctx, H5Acreate2(obj, name, H5T_STD_I32LE, space.get(), H5P_DEFAULT,
                                       H5P_DEFAULT),
                       H5Aclose, what, "write");
    ctx.call([&] { return H5Awrite(attr.get(), H5T_NATIVE_INT32, &value); }, what, "write");
}

bool has_attr(hid_t obj, const char* name) { return H5Aexists(obj, name) > 0; }

/// Writes (or, with `exists`, rewrites) a scalar int64 attribute.
void write_i64_attr(const Ctx& ctx, hid_t obj, const char* name, int64_t value, bool exists) {
    const std::string what = std::string("attribute ") + name;
    Hid attr;
    if (exists) {
        attr = checked(ctx, H5Aopen(obj, name, H5P_DEFAULT), H5Aclose, what, "open");
    } else {
        Hid space = checked(ctx, H5Screate(H5S_SCALAR), H5Sclose, what, "write");
        attr = checked(ctx, H5Acreate2(obj, name, H5T_STD_I64LE, space.get(), H5P_DEFAULT,
                                       H5P_DEFAULT),
                       H5Aclose, what, "write");
    }
    ctx.call([&] { return H5Awrite(attr.get(), H5T_NATIVE_INT64, &value); }, what, "write");
}

int64_t read_i64_attr(const Ctx& ctx, hid_t obj, const char* name) {
    const std::string what = std::string("attribute ") + name;
    int64_t value = 0;
    Hid attr = checked(ctx, H5Aopen(obj, name, H5P_DEFAULT), H5Aclose, what, "open");
    ctx.call([&] { return H5Aread(attr.get(), H5T_NATIVE_INT64, &value); }, what, "read");
    return value;
}

std::string read_string_attr(const Ctx& ctx, hid_t obj, const char* name) {
    const std::string what = std::string("attribute ") + name;
    Hid attr = checked(ctx, H5Aopen(obj, name, H5P_DEFAULT), H5Aclose, what, "open");
    Hid type = checked(ctx, H5Aget_type(attr.get()), H5Tclose, what, "read");
    if (H5Tget_class(type.get()) != H5T_STRING) {
        throw engine::IoError(ctx.path + ": " + what + " is not a string");
    }
    if (H5Tis_variable_str(type.get()) > 0) {
        Hid mem = vlen_string_type();
        char* p = nullptr;
        ctx.call([&] { return H5Aread(attr.get(), mem.get(), &p); }, what, "read");
        std::string s = p != nullptr ? p : "";
        H5free_memory(p);
        return s;
    }
    const size_t n = H5Tget_size(type.get());
    std::string s(n, '\0');
    Hid mem = checked(ctx, H5Tcopy(H5T_C_S1), H5Tclose, what, "read");
    H5Tset_size(mem.get(), n);
    ctx.call([&] { return H5Aread(attr.get(), mem.get(), s.data()); }, what, "read");
    s.resize(std::strlen(s.c_str()));
    return s;
}

/// File access properties of a writer, with bounded caches: HDF5's adaptive metadata cache grows
/// to 32 MiB as a file's chunk indexes grow, and its chunk caches (below) grew too: a run's peak
/// RSS grew with its object count (+29 % from 200 to 2,000 objects).
Hid bounded_cache_fapl(const Ctx& ctx) {
    Hid fapl = checked(ctx, H5Pcreate(H5P_FILE_ACCESS), H5Pclose, "", "create");
    H5AC_cache_config_t config{};
    config.version = H5AC__CURR_CACHE_CONFIG_VERSION;
    ctx.call([&] { return H5Pget_mdc_config(fapl.get(), &config); }, "", "create");
    config.set_initial_size = 1;
    config.initial_size = 1 << 20;
    config.max_size = 4 << 20;
    config.min_size = 1 << 20;
    ctx.call([&] { return H5Pset_mdc_config(fapl.get(), &config); }, "", "create");
    // No raw-data chunk cache for writers: it (1 MiB per dataset by default, ~170 datasets)
    // kept filling with chunks that appends never touch again. An append reads back at most the
    // last partial chunk, which the OS has cached; the run of 1,200 small objects got faster.
    ctx.call([&] { return H5Pset_cache(fapl.get(), 0, 521, 0, 1.0); }, "", "create");
    return fapl;
}

/// Opens the existing file ctx.path. \throws engine::IoError ("no such file", HDF5's reason).
Hid open_existing(const Ctx& ctx, unsigned flags) {
    std::error_code ec;
    if (!fs::exists(ctx.path, ec)) throw engine::IoError(ctx.path + ": no such file");
    const Hid fapl = (flags & H5F_ACC_RDWR) != 0 ? bounded_cache_fapl(ctx) : Hid{};
    return checked(ctx, H5Fopen(ctx.path.c_str(), flags, fapl.valid() ? fapl.get() : H5P_DEFAULT),
                   H5Fclose, "", "open");
}

/// Checks the format attributes of an opened store file and returns its format version.
/// \throws engine::IoError for a file that is not a store of a version in
/// [oldest, kStoreFormatVersion].
int32_t check_store_header(const Ctx& ctx, hid_t root, int32_t oldest) {
    const std::string& path = ctx.path;
    int32_t version = 0;
    if (!has_attr(root, "format")) {
        throw engine::IoError(path + ": not a voxsphere store (no format attribute)");
    }
    const std::string format = read_string_attr(ctx, root, "format");
    if (format != kFormatName) {
        throw engine::IoError(path + ": not a voxsphere store (format '" + format + "')");
    }
    if (!has_attr(root, "format_version")) {
        throw engine::IoError(path + ": not a voxsphere store (no format_version attribute)");
    }
    {
        Hid attr = checked(ctx, H5Aopen(root, "format_version", H5P_DEFAULT), H5Aclose,
                           "attribute format_version", "open");
        ctx.call([&] { return H5Aread(attr.get(), H5T_NATIVE_INT32, &version); },
                 "attribute format_version", "read");
    }
    if (version > kStoreFormatVersion) {
        throw engine::IoError(path + ": store format version " + std::to_string(version) +
                              " is newer than this voxsphere (" +
                              std::to_string(kStoreFormatVersion) + ")");
    }
    if (version < oldest) {
        throw engine::IoError(path + ": store format version " + std::to_string(version) +
                              " is older than this voxsphere " +
                              (oldest == kStoreFormatVersion ? "appends to" : "reads") + " (" +
                              std::to_string(oldest) +
                              "); run again with --overwrite to rewrite it");
    }
    return version;
}

/// An opened dataset of a store being read.
struct Opened {
    std::string name;
    Hid ds;
    hsize_t width = 1;
    hsize_t rows = 0;
};

Opened open_dataset(const Ctx& ctx, hid_t file, const std::string& name) {
    Opened o;
    o.name = name;
    if (H5Lexists(file, name.substr(0, name.find('/', 1)).c_str(), H5P_DEFAULT) <= 0 ||
        H5Lexists(file, name.c_str(), H5P_DEFAULT) <= 0) {
        H5Eclear2(H5E_DEFAULT);
        throw engine::IoError(ctx.path + ": " + name + ": missing (damaged store?)");
    }
    o.ds = checked(ctx, H5Dopen2(file, name.c_str(), H5P_DEFAULT), H5Dclose, name, "open");
    Hid space = checked(ctx, H5Dget_space(o.ds.get()), H5Sclose, name, "open");
    hsize_t dims[H5S_MAX_RANK] = {0};
    const int rank = H5Sget_simple_extent_ndims(space.get());
    if (rank < 1 || rank > 2) throw engine::IoError(ctx.path + ": " + name + ": bad rank");
    H5Sget_simple_extent_dims(space.get(), dims, nullptr);
    o.rows = dims[0];
    o.width = rank == 2 ? dims[1] : 1;
    return o;
}

/// Selects rows [offset, offset + n) of `o` and returns (file space, memory space).
std::pair<Hid, Hid> select_rows(const Ctx& ctx, const Opened& o, hsize_t offset, hsize_t n) {
    if (offset + n > o.rows) {
        throw engine::IoError(ctx.path + ": " + o.name + ": rows " + std::to_string(offset) +
                              ".." + std::to_string(offset + n) + " beyond its " +
                              std::to_string(o.rows) + " rows (damaged store?)");
    }
    Hid fspace = checked(ctx, H5Dget_space(o.ds.get()), H5Sclose, o.name, "read");
    const hsize_t start[2] = {offset, 0};
    const hsize_t count[2] = {n, o.width};
    ctx.call([&] {
        return H5Sselect_hyperslab(fspace.get(), H5S_SELECT_SET, start, nullptr, count, nullptr);
    }, o.name, "select");
    Hid mspace = checked(ctx, H5Screate_simple(rank_of(o.width), count, nullptr), H5Sclose,
                         o.name, "read");
    return {std::move(fspace), std::move(mspace)};
}

template <class T>
std::vector<T> read_rows(const Ctx& ctx, const Opened& o, hid_t mem_type, hsize_t offset,
                         hsize_t n) {
    std::vector<T> out(n * o.width);
    if (n == 0) return out;
    auto spaces = select_rows(ctx, o, offset, n);  // no structured binding: clang 14 (fuzz)
    const Hid &fspace = spaces.first, &mspace = spaces.second;  // cannot capture those
    ctx.call([&] {
        return H5Dread(o.ds.get(), mem_type, mspace.get(), fspace.get(), H5P_DEFAULT,
                       out.data());
    }, o.name, "read");
    return out;
}

std::vector<std::string> read_strings(const Ctx& ctx, const Opened& o, hsize_t offset,
                                      hsize_t n) {
    std::vector<std::string> out(n);
    if (n == 0) return out;
    auto spaces = select_rows(ctx, o, offset, n);  // no structured binding: clang 14 (fuzz)
    const Hid &fspace = spaces.first, &mspace = spaces.second;  // cannot capture those
    Hid mem = vlen_string_type();
    std::vector<char*> buf(n, nullptr);
    ctx.call([&] {
        return H5Dread(o.ds.get(), mem.get(), mspace.get(), fspace.get(), H5P_DEFAULT,
                       buf.data());
    }, o.name, "read");
    for (hsize_t i = 0; i < n; ++i) out[i] = buf[i] != nullptr ? buf[i] : "";
#if H5_VERSION_GE(1, 12, 0)
    H5Treclaim(mem.get(), mspace.get(), H5P_DEFAULT, buf.data());
#else
    H5Dvlen_reclaim(mem.get(), mspace.get(), H5P_DEFAULT, buf.data());
#endif
    return out;
}

std::string index_name(const char* column) { return std::string("/index/") + column; }

hsize_t chunk_rows_for(hsize_t row_bytes) {
    return std::clamp<hsize_t>(kRaggedChunkBytes / row_bytes, 1024, 65536);
}

std::string iso_now() {
    const std::time_t t = std::time(nullptr);
    std::tm tm{};
    gmtime_r(&t, &tm);
    char buf[32];
    std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
    return buf;
}

template <class T>
void check_width(const std::string& path, const std::string& id, const char* what,
                 const std::vector<T>& v, size_t width) {
    if (v.size() % width != 0) {
        throw engine::InvalidInput(path + ": object '" + id + "': " + what + " has " +
                                   std::to_string(v.size()) + " values, not a multiple of " +
                                   std::to_string(width));
    }
}

engine::ObjectStatus parse_status(const std::string& s) {
    if (s == "done") return engine::ObjectStatus::done;
    if (s == "failed") return engine::ObjectStatus::failed;
    return engine::ObjectStatus::pending;
}

}  // namespace

// ================================================================================= writer ====

struct StoreWriter::Impl {
    Ctx ctx;
    Hid file;
    std::vector<Appendable> str_cols, i64_cols, i32_cols, f64_cols, flag_cols;
    std::vector<Appendable> ragged;
    Appendable timing_stage;
    Hid vlen;
    Hid dxpl;
    std::unordered_set<std::string> ids;
    bool broken = false;
    Appendable descriptors;        ///< created with the first object that has descriptors
    hsize_t objects = 0;           ///< objects appended (rows of the index)
    // Chunk rows: a part (StoreTags::part, one object) gets small chunks, since HDF5 allocates
    // whole chunks (a part of a small object took 2.8 MB with the main file's chunks).
    hsize_t index_chunk = kIndexChunkRows, small_chunk = kSmallChunkRows;
    bool part = false;

    template <class T>
    void create_columns(const std::vector<Column<T>>& cols, std::vector<Appendable>& out) {
        for (const auto& c : cols) {
            out.push_back(create_appendable(ctx, file.get(), index_name(c.name),
                                            file_type<Stored<T>>(), native_type<Stored<T>>(),
                                            c.width, index_chunk, false));
        }
    }

    template <class T>
    void append_columns(const std::vector<Column<T>>& cols, std::vector<Appendable>& out,
                        IndexRow& row) {
        for (size_t i = 0; i < cols.size(); ++i) {
            const T* v = cols[i].at(row);
            std::vector<Stored<T>> buf(v, v + cols[i].width);
            append_rows(ctx, dxpl.get(), out[i], buf.data(), 1);
        }
    }
};

StoreWriter::StoreWriter(const std::string& path, const std::string& config_toml,
                         bool overwrite, const StoreTags& tags)
    : impl_(std::make_unique<Impl>()) {
    silence_hdf5();
    Impl& s = *impl_;
    s.ctx.path = path;
    std::error_code ec;
    if (!overwrite && fs::exists(path, ec)) {
        throw engine::IoError(path + ": exists (use --overwrite)");
    }
    errno = 0;
    // Parts use HDF5's 1.10 file format: its chunk indexes of one-chunk datasets take a few
    // bytes where the 1.8 format's B-trees took ~2 KiB per dataset (parts have ~170 datasets).
    Hid fapl = bounded_cache_fapl(s.ctx);
    if (tags.part)
        s.ctx.call([&] {
            return H5Pset_libver_bounds(fapl.get(), H5F_LIBVER_V110, H5F_LIBVER_V110);
        }, "", "create");
    const hid_t f = H5Fcreate(path.c_str(), overwrite ? H5F_ACC_TRUNC : H5F_ACC_EXCL,
                              H5P_DEFAULT, fapl.get());
    if (f < 0) {
        const int saved = errno;
        const ErrorInfo info = take_error();
        std::string reason = info.innermost;
        if (saved == ENOSPC || info.disk_full) {
            reason = "write failed (disk full?)";
        } else if (reason.empty() && saved != 0) {
            reason = std::strerror(saved);
        }
        throw engine::IoError(path + ": cannot create store: " + reason);
    }
    s.file = Hid(f, H5Fclose);
    s.vlen = vlen_string_type();
    s.dxpl = small_buffer_dxpl(s.ctx);

    const hid_t root = s.file.get();
    write_string_attr(s.ctx, root, "format", kFormatName);
    write_int_attr(s.ctx, root, "format_version", kStoreFormatVersion);
    write_string_attr(s.ctx, root, "software_version", VOXSPHERE_VERSION);
    write_string_attr(s.ctx, root, "config", config_toml);
    write_string_attr(s.ctx, root, "created", iso_now());
    write_string_attr(s.ctx, root, "config_hash", tags.config_hash);
    write_i64_attr(s.ctx, root, "generation", tags.generation, false);
    if (tags.part) {
        s.part = true;
        s.index_chunk = 1;
        s.small_chunk = 64;
    }

    const Schema& sc = schema();
    for (const auto& c : sc.str) {
        s.str_cols.push_back(create_appendable(s.ctx, root, index_name(c.name), s.vlen.get(),
                                               s.vlen.get(), 1, s.index_chunk, false));
    }
    s.create_columns(sc.i64, s.i64_cols);
    s.create_columns(sc.i32, s.i32_cols);
    s.create_columns(sc.f64, s.f64_cols);
    s.create_columns(sc.flag, s.flag_cols);
    // A part is not compressed: it lives until the run's end, when the merge has compressed its
    // object into the main file, and deflating every object twice (part, then the main file's
    // working copy) was ~8 % of a batch run of 5k-vertex objects (session 9). A part takes
    // ~2.5x the disk of a compressed one meanwhile.
    for (const auto& r : kRaggedSpecs) {
        s.ragged.push_back(create_appendable(s.ctx, root, r.name, kind_file(r.kind),
                                             kind_native(r.kind), r.width,
                                             r.compress
                                                 ? (s.part ? 1024 : chunk_rows_for(
                                                                        r.width * kind_size(r.kind)))
                                                 : s.small_chunk,
                                             r.compress && !s.part));
    }
    s.timing_stage = create_appendable(s.ctx, root, kTimingStage, s.vlen.get(), s.vlen.get(), 1,
                                       s.small_chunk, false);
    s.ctx.call([&] { return H5Fflush(root, H5F_SCOPE_LOCAL); }, "", "flush");
}

StoreWriter::StoreWriter(const std::string& path, AppendExisting)
    : impl_(std::make_unique<Impl>()) {
    silence_hdf5();
    Impl& s = *impl_;
    s.ctx.path = path;
    s.file = open_existing(s.ctx, H5F_ACC_RDWR);
    const hid_t root = s.file.get();
    (void)check_store_header(s.ctx, root, kStoreFormatVersion);
    s.vlen = vlen_string_type();
    s.dxpl = small_buffer_dxpl(s.ctx);
    auto reopen = [&](const std::string& name, hid_t mem_type) {
        Opened o = open_dataset(s.ctx, root, name);
        Appendable a;
        a.name = name;
        a.ds = std::move(o.ds);
        a.mem_type = mem_type;
        a.width = o.width;
        a.rows = o.rows;
        return a;
    };
    const Schema& sc = schema();
    for (const auto& c : sc.str) s.str_cols.push_back(reopen(index_name(c.name), s.vlen.get()));
    auto reopen_columns = [&](const auto& cols, std::vector<Appendable>& out, auto tag) {
        using T = decltype(tag);
        for (const auto& c : cols)
            out.push_back(reopen(index_name(c.name), native_type<Stored<T>>()));
    };
    reopen_columns(sc.i64, s.i64_cols, int64_t{});
    reopen_columns(sc.i32, s.i32_cols, int32_t{});
    reopen_columns(sc.f64, s.f64_cols, double{});
    reopen_columns(sc.flag, s.flag_cols, bool{});
    for (const auto& r : kRaggedSpecs) s.ragged.push_back(reopen(r.name, kind_native(r.kind)));
    s.timing_stage = reopen(kTimingStage, s.vlen.get());
    // A main file is only ever written whole (io/run_store): every index column has one length.
    const hsize_t rows = s.str_cols.front().rows;
    for (const auto* group : {&s.str_cols, &s.i64_cols, &s.i32_cols, &s.f64_cols, &s.flag_cols})
        for (const auto& a : *group)
            if (a.rows != rows)
                throw engine::IoError(path + ": " + a.name + ": " + std::to_string(a.rows) +
                                      " rows, the index has " + std::to_string(rows) +
                                      " (damaged store?)");
    s.objects = rows;
    const Opened ids = open_dataset(s.ctx, root, index_name("id"));
    for (auto& id : read_strings(s.ctx, ids, 0, rows)) s.ids.insert(std::move(id));
    if (H5Lexists(root, "/descriptors", H5P_DEFAULT) > 0 &&
        H5Lexists(root, kDescriptorMatrix, H5P_DEFAULT) > 0) {
        s.descriptors = reopen(kDescriptorMatrix, H5T_NATIVE_FLOAT);
        if (s.descriptors.rows != rows)
            throw engine::IoError(path + ": " + kDescriptorMatrix + ": " +
                                  std::to_string(s.descriptors.rows) + " rows, the index has " +
                                  std::to_string(rows) + " (damaged store?)");
    }
    H5Eclear2(H5E_DEFAULT);
}

void StoreWriter::set_generation(int64_t generation) {
    Impl& s = *impl_;
    if (!s.file.valid()) throw engine::IoError(s.ctx.path + ": store is closed");
    write_i64_attr(s.ctx, s.file.get(), "generation", generation,
                   has_attr(s.file.get(), "generation"));
}

StoreWriter::~StoreWriter() {
    try {
        close();
    } catch (...) {
        // The destructor never throws; call close() to see the error.
        H5Eclear2(H5E_DEFAULT);
    }
}

IndexRow index_row(const engine::ObjectRecord& rec) {
    IndexRow row;
    row.id = rec.id;
    row.source = rec.source;
    row.status = engine::to_string(rec.status);
    row.reason = rec.reason;
    row.failed_stage = rec.failed_stage;
    row.method = rec.method;
    row.metadata = rec.metadata;
    row.host = rec.host;
    row.rank = rec.rank;
    row.label = rec.label;
    row.sh_degree = rec.sh_degree;
    row.metrics = rec.metrics;
    row.extract = rec.extract;
    row.split_vertices = rec.surface.split_vertices;
    row.midpoint_vertices = rec.surface.midpoint_vertices;
    row.north = rec.north;
    row.south = rec.south;
    row.latitude_report = rec.latitude_report;
    row.longitude_report = rec.longitude_report;
    row.optimize = rec.optimize;
    row.clusters = rec.clusters;
    row.cluster_sizes = join_list(rec.clusters.sizes);
    row.method_reason = rec.method_reason;
    row.hierarchy = rec.hierarchy;
    const auto& h = rec.hierarchy;
    row.hierarchy_vertices = join_list(h.vertices);
    row.hierarchy_flips_inserted = join_list(h.flips_inserted);
    row.hierarchy_flips = join_list(h.flips);
    row.hierarchy_area_distortion = join_list(h.area_distortion);
    row.hierarchy_iterations = join_list(h.iterations);
    row.hierarchy_seconds = join_list(h.seconds);
    row.frame = rec.frame;
    row.kernel = rec.kernel;
    row.repair = rec.repair;
    for (const auto& t : rec.timings) row.total_seconds += t.seconds;
    row.normalize_translation = rec.normalize_translation;
    row.normalize_rotation = rec.normalize_rotation;
    row.normalize_parameter_rotation = rec.normalize_parameter_rotation;
    row.ellipsoid_axes = rec.ellipsoid_axes;
    row.shape_scale = rec.shape_scale;
    row.vertices = static_cast<int64_t>(rec.surface.vertices.size() / 3);
    row.triangles = static_cast<int64_t>(rec.surface.triangles.size() / 3);
    row.reconstruction = rec.reconstruction;
    return row;
}

void StoreWriter::append(const engine::ObjectRecord& rec) {
    silence_hdf5();
    Impl& s = *impl_;
    const std::string& path = s.ctx.path;
    if (!s.file.valid()) throw engine::IoError(path + ": store is closed");
    if (s.broken) throw engine::IoError(path + ": store unusable after an earlier write error");
    if (rec.id.empty()) throw engine::InvalidInput(path + ": object with an empty id");
    if (s.ids.count(rec.id) != 0) {
        throw engine::InvalidInput(path + ": duplicate object '" + rec.id + "'");
    }
    const auto& sf = rec.surface;
    check_width(path, rec.id, "surface.vertices", sf.vertices, 3);
    check_width(path, rec.id, "surface.lattice", sf.lattice, 3);
    check_width(path, rec.id, "surface.triangles", sf.triangles, 3);
    check_width(path, rec.id, "surface.quads", sf.quads, 4);
    check_width(path, rec.id, "sphere", rec.sphere, 3);
    check_width(path, rec.id, "coefficients", rec.coefficients, 3);
    check_width(path, rec.id, "kernel_runs", rec.kernel_runs, 4);
    check_width(path, rec.id, "repair_changes", rec.repair_changes, 4);
    check_width(path, rec.id, "repair_runs", rec.repair_runs, 4);
    if (!sf.ring_edge.empty() && sf.ring_edge.size() != sf.ring.neighbors.size()) {
        throw engine::InvalidInput(path + ": object '" + rec.id + "': surface.ring_edge has " +
                                   std::to_string(sf.ring_edge.size()) +
                                   " values, ring has " +
                                   std::to_string(sf.ring.neighbors.size()));
    }

    IndexRow row = index_row(rec);

    auto& rg = s.ragged;
    auto off = [&](Ragged r) { return static_cast<int64_t>(rg[r].rows); };
    const auto n3 = [](size_t n, size_t w) { return static_cast<int64_t>(n / w); };
    row.vertex_offset = off(kVertices);
    row.vertices = n3(sf.vertices.size(), 3);
    row.lattice_offset = off(kLattice);
    row.lattice_count = n3(sf.lattice.size(), 3);
    row.triangle_offset = off(kTriangles);
    row.triangles = n3(sf.triangles.size(), 3);
    row.quad_offset = off(kQuads);
    row.quads = n3(sf.quads.size(), 4);
    row.ring_offsets_offset = off(kRingOffsets);
    row.ring_offsets_count = static_cast<int64_t>(sf.ring.offsets.size());
    row.ring_offset = off(kRing);
    row.ring_count = static_cast<int64_t>(sf.ring.neighbors.size());
    row.ring_edge_offset = off(kRingEdge);
    row.ring_edge_count = static_cast<int64_t>(sf.ring_edge.size());
    row.sphere_offset = off(kSphere);
    row.sphere_count = n3(rec.sphere.size(), 3);
    row.theta_offset = off(kTheta);
    row.theta_count = static_cast<int64_t>(rec.theta.size());
    row.phi_offset = off(kPhi);
    row.phi_count = static_cast<int64_t>(rec.phi.size());
    row.coefficient_offset = off(kCoefficients);
    row.coefficient_count = n3(rec.coefficients.size(), 3);
    row.timing_offset = static_cast<int64_t>(s.timing_stage.rows);
    row.timing_count = static_cast<int64_t>(rec.timings.size());
    row.recon_offset = off(kReconDegree);
    row.recon_count = static_cast<int64_t>(rec.reconstruction.size());
    row.kernel_run_offset = off(kKernelRuns);
    row.kernel_run_count = n3(rec.kernel_runs.size(), 4);
    row.repair_change_offset = off(kRepairChanges);
    row.repair_change_count = n3(rec.repair_changes.size(), 4);
    row.repair_run_offset = off(kRepairRuns);
    row.repair_run_count = n3(rec.repair_runs.size(), 4);

    const auto dim = static_cast<hsize_t>(rec.descriptors.size());
    if (dim > 0 && s.descriptors.ds.valid() && dim != s.descriptors.width)
        throw engine::InvalidInput(path + ": object '" + rec.id + "': " + std::to_string(dim) +
                                   " descriptors, the store's matrix has " +
                                   std::to_string(s.descriptors.width));
    row.normalized_offset = off(kNormalizedCoefficients);
    row.normalized_count = n3(rec.normalized_coefficients.size(), 3);

    // From here on a failure leaves datasets of unknown length: the writer becomes unusable.
    s.broken = true;
    const Ctx& c = s.ctx;
    auto put = [&](Ragged r, const auto& v, int64_t rows) {
        append_rows(c, s.dxpl.get(), rg[r], v.data(), static_cast<hsize_t>(rows));
    };
    put(kVertices, sf.vertices, row.vertices);
    put(kLattice, sf.lattice, row.lattice_count);
    put(kTriangles, sf.triangles, row.triangles);
    put(kQuads, sf.quads, row.quads);
    put(kRingOffsets, sf.ring.offsets, row.ring_offsets_count);
    put(kRing, sf.ring.neighbors, row.ring_count);
    put(kRingEdge, sf.ring_edge, row.ring_edge_count);
    put(kSphere, rec.sphere, row.sphere_count);
    put(kTheta, rec.theta, row.theta_count);
    put(kPhi, rec.phi, row.phi_count);
    put(kCoefficients, rec.coefficients, row.coefficient_count);

    const size_t nt = rec.timings.size();
    std::vector<const char*> stages(nt);
    std::vector<double> seconds(nt);
    std::vector<int64_t> record_bytes(nt), peak_rss(nt);
    for (size_t i = 0; i < nt; ++i) {
        stages[i] = rec.timings[i].stage.c_str();
        seconds[i] = rec.timings[i].seconds;
        record_bytes[i] = rec.timings[i].record_bytes;
        peak_rss[i] = rec.timings[i].peak_rss_bytes;
    }
    append_rows(c, s.dxpl.get(), s.timing_stage, stages.data(), nt);
    put(kTimingSeconds, seconds, row.timing_count);
    put(kTimingRecordBytes, record_bytes, row.timing_count);
    put(kTimingPeakRss, peak_rss, row.timing_count);

    const size_t nr = rec.reconstruction.size();
    std::vector<int32_t> degree(nr);
    std::vector<double> rms(nr), mx(nr), rms_vox(nr), max_vox(nr), volume(nr), vol_rel(nr);
    std::vector<double> mesh_volume(nr), mesh_area(nr), mesh_vol_rel(nr);
    std::vector<double> held_rms(nr), held_max(nr), held_rms_vox(nr), held_max_vox(nr);
    for (size_t i = 0; i < nr; ++i) {
        const auto& e = rec.reconstruction[i];
        degree[i] = e.degree;
        rms[i] = e.rms;
        mx[i] = e.max;
        rms_vox[i] = e.rms_voxels;
        max_vox[i] = e.max_voxels;
        volume[i] = e.volume;
        vol_rel[i] = e.volume_rel_error;
        mesh_volume[i] = e.mesh_volume;
        mesh_area[i] = e.mesh_area;
        mesh_vol_rel[i] = e.mesh_volume_rel_error;
        held_rms[i] = e.heldback_rms;
        held_max[i] = e.heldback_max;
        held_rms_vox[i] = e.heldback_rms_voxels;
        held_max_vox[i] = e.heldback_max_voxels;
    }
    put(kReconDegree, degree, row.recon_count);
    put(kReconRms, rms, row.recon_count);
    put(kReconMax, mx, row.recon_count);
    put(kReconRmsVoxels, rms_vox, row.recon_count);
    put(kReconMaxVoxels, max_vox, row.recon_count);
    put(kReconVolume, volume, row.recon_count);
    put(kReconVolumeRel, vol_rel, row.recon_count);
    put(kReconMeshVolume, mesh_volume, row.recon_count);
    put(kReconMeshArea, mesh_area, row.recon_count);
    put(kReconMeshVolumeRel, mesh_vol_rel, row.recon_count);
    put(kReconHeldbackRms, held_rms, row.recon_count);
    put(kReconHeldbackMax, held_max, row.recon_count);
    put(kReconHeldbackRmsVoxels, held_rms_vox, row.recon_count);
    put(kReconHeldbackMaxVoxels, held_max_vox, row.recon_count);
    put(kNormalizedCoefficients, rec.normalized_coefficients, row.normalized_count);

    // Descriptor matrix row (row i = index row i; NaN for objects without descriptors).
    if (dim > 0 && !s.descriptors.ds.valid()) {
        s.descriptors = create_appendable(c, s.file.get(), kDescriptorMatrix, H5T_IEEE_F32LE,
                                          H5T_NATIVE_FLOAT, dim,
                                          s.part ? 1 : descriptor_chunk_rows(dim), false);
        const std::vector<float> nan_rows(s.objects * dim, std::numeric_limits<float>::quiet_NaN());
        append_rows(c, s.dxpl.get(), s.descriptors, nan_rows.data(), s.objects);
    }
    if (s.descriptors.ds.valid()) {
        if (dim > 0) {
            append_rows(c, s.dxpl.get(), s.descriptors, rec.descriptors.data(), 1);
        } else {
            const std::vector<float> nan_row(s.descriptors.width,
                                             std::numeric_limits<float>::quiet_NaN());
            append_rows(c, s.dxpl.get(), s.descriptors, nan_row.data(), 1);
        }
    }
    put(kKernelRuns, rec.kernel_runs, row.kernel_run_count);
    put(kRepairChanges, rec.repair_changes, row.repair_change_count);
    put(kRepairRuns, rec.repair_runs, row.repair_run_count);

    // The index row last: a row present in every index column means the object is whole.
    const Schema& sc = schema();
    for (size_t i = 0; i < sc.str.size(); ++i) {
        const char* p = sc.str[i].at(row)->c_str();
        append_rows(c, s.dxpl.get(), s.str_cols[i], &p, 1);
    }
    s.append_columns(sc.i64, s.i64_cols, row);
    s.append_columns(sc.i32, s.i32_cols, row);
    s.append_columns(sc.f64, s.f64_cols, row);
    s.append_columns(sc.flag, s.flag_cols, row);
    c.call([&] { return H5Fflush(s.file.get(), H5F_SCOPE_LOCAL); }, "", "flush");
    s.ids.insert(rec.id);
    ++s.objects;
    s.broken = false;
}

void StoreWriter::close() {
    if (!impl_ || !impl_->file.valid()) return;
    silence_hdf5();
    Impl& s = *impl_;
    s.str_cols.clear();
    s.i64_cols.clear();
    s.i32_cols.clear();
    s.f64_cols.clear();
    s.flag_cols.clear();
    s.ragged.clear();
    s.timing_stage = Appendable{};
    s.descriptors = Appendable{};
    s.vlen.reset();
    s.dxpl.reset();
    errno = 0;
    const herr_t r = s.file.close();
    const int saved = errno;
    if (r < 0) s.ctx.fail("", "close", saved);
}

// ================================================================================= reader ====

struct StoreReader::Impl {
    Ctx ctx;
    Hid file;
    std::string config, software, created, hash;
    int32_t version = 0;
    int64_t generation = 0;
    std::vector<IndexRow> index;
    std::unordered_map<std::string, int64_t> by_id;

    /// A column a later format version added, absent from this (older) store.
    template <class T>
    [[nodiscard]] bool absent(const Column<T>& c) const {
        return c.since > version && H5Lexists(file.get(), index_name(c.name).c_str(),
                                              H5P_DEFAULT) <= 0;
    }

    template <class T>
    void load_columns(const std::vector<Column<T>>& cols, hsize_t n) {
        for (const auto& c : cols) {
            if (absent(c)) continue;
            const Opened o = open_dataset(ctx, file.get(), index_name(c.name));
            if (o.width != c.width) {
                throw engine::IoError(ctx.path + ": " + o.name + ": width " +
                                      std::to_string(o.width) + ", expected " +
                                      std::to_string(c.width));
            }
            const auto v = read_rows<Stored<T>>(ctx, o, native_type<Stored<T>>(), 0, n);
            for (hsize_t i = 0; i < n; ++i) {
                T* dst = c.at(index[i]);
                for (hsize_t k = 0; k < c.width; ++k) {
                    dst[k] = static_cast<T>(v[i * c.width + k]);
                }
            }
        }
    }
};

StoreReader::StoreReader(const std::string& path) : impl_(std::make_unique<Impl>()) {
    silence_hdf5();
    Impl& s = *impl_;
    s.ctx.path = path;
    std::error_code ec;
    if (!fs::exists(path, ec)) throw engine::IoError(path + ": no such file");
    if (H5Fis_hdf5(path.c_str()) <= 0) {
        H5Eclear2(H5E_DEFAULT);
        throw engine::IoError(path + ": not an HDF5 file");
    }
    s.file = checked(s.ctx, H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose, "",
                     "open");
    const hid_t root = s.file.get();
    s.version = check_store_header(s.ctx, root, kOldestReadableStoreVersion);
    if (has_attr(root, "config")) s.config = read_string_attr(s.ctx, root, "config");
    if (has_attr(root, "software_version")) {
        s.software = read_string_attr(s.ctx, root, "software_version");
    }
    if (has_attr(root, "created")) s.created = read_string_attr(s.ctx, root, "created");
    if (has_attr(root, "config_hash")) s.hash = read_string_attr(s.ctx, root, "config_hash");
    if (has_attr(root, "generation")) s.generation = read_i64_attr(s.ctx, root, "generation");

    // Objects = the shortest index column: a longer column is an interrupted append.
    const Schema& sc = schema();
    hsize_t n = ~hsize_t{0};
    auto shortest = [&](const auto& cols) {
        for (const auto& c : cols) {
            if (s.absent(c)) continue;
            const Opened o = open_dataset(s.ctx, root, index_name(c.name));
            n = std::min(n, o.rows);
        }
    };
    shortest(sc.str);
    shortest(sc.i64);
    shortest(sc.i32);
    shortest(sc.f64);
    shortest(sc.flag);
    s.index.resize(n);
    for (const auto& c : sc.str) {
        const Opened o = open_dataset(s.ctx, root, index_name(c.name));
        auto v = read_strings(s.ctx, o, 0, n);
        for (hsize_t i = 0; i < n; ++i) *c.at(s.index[i]) = std::move(v[i]);
    }
    s.load_columns(sc.i64, n);
    s.load_columns(sc.i32, n);
    s.load_columns(sc.f64, n);
    s.load_columns(sc.flag, n);

    // Reconstruction errors (a few rows per object) are loaded with the index.
    hsize_t recon_rows = 0;
    for (const auto& r : s.index) {
        recon_rows = std::max(recon_rows, static_cast<hsize_t>(r.recon_offset + r.recon_count));
    }
    std::vector<std::vector<double>> f(kRaggedCount);
    std::vector<int32_t> degree;
    for (int k = kReconDegree; k <= kReconHeldbackMaxVoxels; ++k) {
        if (k >= kReconHeldbackRms && s.version < kFidelityVersion &&
            H5Lexists(root, kRaggedSpecs[k].name, H5P_DEFAULT) <= 0) {
            f[k].assign(recon_rows, engine::kNaN);  // absent from older stores
            continue;
        }
        const Opened o = open_dataset(s.ctx, root, kRaggedSpecs[k].name);
        if (k == kReconDegree) {
            degree = read_rows<int32_t>(s.ctx, o, H5T_NATIVE_INT32, 0, recon_rows);
        } else {
            f[k] = read_rows<double>(s.ctx, o, H5T_NATIVE_DOUBLE, 0, recon_rows);
        }
    }
    for (hsize_t i = 0; i < n; ++i) {
        IndexRow& r = s.index[i];
        if (r.recon_offset < 0 || r.recon_count < 0) {
            throw engine::IoError(path + ": object '" + r.id + "': bad recon_offset/count");
        }
        for (int64_t j = r.recon_offset; j < r.recon_offset + r.recon_count; ++j) {
            const auto u = static_cast<size_t>(j);
            r.reconstruction.push_back({degree[u], f[kReconRms][u], f[kReconMax][u],
                                        f[kReconRmsVoxels][u], f[kReconMaxVoxels][u],
                                        f[kReconVolume][u], f[kReconVolumeRel][u],
                                        f[kReconMeshVolume][u], f[kReconMeshArea][u],
                                        f[kReconMeshVolumeRel][u], f[kReconHeldbackRms][u],
                                        f[kReconHeldbackMax][u], f[kReconHeldbackRmsVoxels][u],
                                        f[kReconHeldbackMaxVoxels][u]});
        }
        s.by_id[r.id] = static_cast<int64_t>(i);
    }
}

StoreReader::~StoreReader() = default;

const std::vector<IndexRow>& StoreReader::index() const { return impl_->index; }
std::string StoreReader::config_toml() const { return impl_->config; }
std::string StoreReader::software_version() const { return impl_->software; }
int32_t StoreReader::format_version() const { return impl_->version; }
std::string StoreReader::created() const { return impl_->created; }
int64_t StoreReader::generation() const { return impl_->generation; }
std::string StoreReader::config_hash() const { return impl_->hash; }

int64_t StoreReader::find(const std::string& id) const {
    const auto it = impl_->by_id.find(id);
    return it == impl_->by_id.end() ? -1 : it->second;
}

engine::ObjectRecord StoreReader::read_object(const std::string& id, bool with_arrays) const {
    silence_hdf5();
    const Impl& s = *impl_;
    const int64_t i = find(id);
    if (i < 0) throw engine::InvalidInput(s.ctx.path + ": no object '" + id + "'");
    const IndexRow& r = s.index[static_cast<size_t>(i)];
    const hid_t root = s.file.get();

    engine::ObjectRecord rec;
    rec.id = r.id;
    rec.source = r.source;
    rec.label = r.label;
    rec.status = parse_status(r.status);
    rec.reason = r.reason;
    rec.failed_stage = r.failed_stage;
    rec.method = r.method;
    rec.metadata = r.metadata;
    rec.host = r.host;
    rec.rank = r.rank;
    rec.frame = r.frame;
    rec.extract = r.extract;
    rec.north = r.north;
    rec.south = r.south;
    rec.latitude_report = r.latitude_report;
    rec.longitude_report = r.longitude_report;
    rec.optimize = r.optimize;
    rec.clusters = r.clusters;
    rec.clusters.sizes = split_list<int32_t>(r.cluster_sizes);
    rec.method_reason = r.method_reason;
    rec.hierarchy = r.hierarchy;
    rec.hierarchy.vertices = split_list<int32_t>(r.hierarchy_vertices);
    rec.hierarchy.flips_inserted = split_list<int64_t>(r.hierarchy_flips_inserted);
    rec.hierarchy.flips = split_list<int64_t>(r.hierarchy_flips);
    rec.hierarchy.area_distortion = split_list<double>(r.hierarchy_area_distortion);
    rec.hierarchy.iterations = split_list<int32_t>(r.hierarchy_iterations);
    rec.hierarchy.seconds = split_list<double>(r.hierarchy_seconds);
    if (rec.optimize.ran) rec.optimize.after = r.metrics;  // the final map's metrics
    rec.metrics = r.metrics;
    rec.sh_degree = r.sh_degree;
    rec.reconstruction = r.reconstruction;
    rec.surface.split_vertices = r.split_vertices;
    rec.surface.midpoint_vertices = r.midpoint_vertices;
    rec.kernel = r.kernel;
    rec.repair = r.repair;

    auto slice = [&]<class T>(std::vector<T>& out, Ragged k, int64_t offset, int64_t count) {
        if (offset < 0 || count < 0) {
            throw engine::IoError(s.ctx.path + ": object '" + id + "': negative offset/count "
                                  "for " + kRaggedSpecs[k].name);
        }
        if (count == 0) return;
        const Opened o = open_dataset(s.ctx, root, kRaggedSpecs[k].name);
        out = read_rows<T>(s.ctx, o, native_type<T>(), static_cast<hsize_t>(offset),
                           static_cast<hsize_t>(count));
    };
    auto& sf = rec.surface;
    if (with_arrays) {  // else metrics and timings only (inspect)
        slice(sf.vertices, kVertices, r.vertex_offset, r.vertices);
        slice(sf.lattice, kLattice, r.lattice_offset, r.lattice_count);
        slice(sf.triangles, kTriangles, r.triangle_offset, r.triangles);
        slice(sf.quads, kQuads, r.quad_offset, r.quads);
        slice(sf.ring.offsets, kRingOffsets, r.ring_offsets_offset, r.ring_offsets_count);
        slice(sf.ring.neighbors, kRing, r.ring_offset, r.ring_count);
        slice(sf.ring_edge, kRingEdge, r.ring_edge_offset, r.ring_edge_count);
        slice(rec.sphere, kSphere, r.sphere_offset, r.sphere_count);
        slice(rec.theta, kTheta, r.theta_offset, r.theta_count);
        slice(rec.phi, kPhi, r.phi_offset, r.phi_count);
        slice(rec.coefficients, kCoefficients, r.coefficient_offset, r.coefficient_count);
        slice(rec.normalized_coefficients, kNormalizedCoefficients, r.normalized_offset,
              r.normalized_count);
        const DescriptorMatrixReader matrix(s.ctx.path, static_cast<int64_t>(s.index.size()));
        if (matrix.dimension() > 0) {
            rec.descriptors.resize(static_cast<size_t>(matrix.dimension()));
            matrix.read(i, 1, rec.descriptors.data());
            if (std::isnan(rec.descriptors[0])) rec.descriptors.clear();
        }
        slice(rec.kernel_runs, kKernelRuns, r.kernel_run_offset, r.kernel_run_count);
        slice(rec.repair_changes, kRepairChanges, r.repair_change_offset,
              r.repair_change_count);
        slice(rec.repair_runs, kRepairRuns, r.repair_run_offset, r.repair_run_count);
    }
    rec.normalize_translation = r.normalize_translation;
    rec.normalize_rotation = r.normalize_rotation;
    rec.normalize_parameter_rotation = r.normalize_parameter_rotation;
    rec.ellipsoid_axes = r.ellipsoid_axes;
    rec.shape_scale = r.shape_scale;

    if (r.timing_count > 0) {
        std::vector<double> seconds;
        std::vector<int64_t> record_bytes, peak_rss;
        slice(seconds, kTimingSeconds, r.timing_offset, r.timing_count);
        slice(record_bytes, kTimingRecordBytes, r.timing_offset, r.timing_count);
        slice(peak_rss, kTimingPeakRss, r.timing_offset, r.timing_count);
        const Opened o = open_dataset(s.ctx, root, kTimingStage);
        const auto stages = read_strings(s.ctx, o, static_cast<hsize_t>(r.timing_offset),
                                         static_cast<hsize_t>(r.timing_count));
        for (size_t j = 0; j < stages.size(); ++j) {
            rec.timings.push_back({stages[j], seconds[j], record_bytes[j], peak_rss[j]});
        }
    }
    return rec;
}

// ======================================================================= descriptor matrix ====

struct DescriptorMatrixReader::Impl {
    Ctx ctx;
    Hid file;
    Opened matrix;
    bool present = false;
    int64_t rows = 0;
    int64_t chunk_rows = 0;
};

DescriptorMatrixReader::DescriptorMatrixReader(const std::string& path, int64_t max_rows)
    : impl_(std::make_unique<Impl>()) {
    silence_hdf5();
    Impl& s = *impl_;
    s.ctx.path = path;
    s.file = open_existing(s.ctx, H5F_ACC_RDONLY);
    if (H5Lexists(s.file.get(), "/descriptors", H5P_DEFAULT) <= 0 ||
        H5Lexists(s.file.get(), kDescriptorMatrix, H5P_DEFAULT) <= 0) {
        H5Eclear2(H5E_DEFAULT);
        return;  // 0 × 0: a store written with descriptors.enabled = false
    }
    s.matrix = open_dataset(s.ctx, s.file.get(), kDescriptorMatrix);
    s.present = true;
    s.rows = static_cast<int64_t>(s.matrix.rows);
    if (max_rows >= 0) s.rows = std::min(s.rows, max_rows);
    Hid dcpl = checked(s.ctx, H5Dget_create_plist(s.matrix.ds.get()), H5Pclose,
                       kDescriptorMatrix, "open");
    hsize_t chunk[2] = {0, 0};
    s.chunk_rows = H5Pget_chunk(dcpl.get(), 2, chunk) > 0 ? static_cast<int64_t>(chunk[0]) : 4096;
}

DescriptorMatrixReader::~DescriptorMatrixReader() = default;

int64_t DescriptorMatrixReader::rows() const { return impl_->rows; }
int64_t DescriptorMatrixReader::dimension() const {
    return impl_->present ? static_cast<int64_t>(impl_->matrix.width) : 0;
}
int64_t DescriptorMatrixReader::chunk_rows() const { return impl_->chunk_rows; }

void DescriptorMatrixReader::read(int64_t first, int64_t count, float* out) const {
    const Impl& s = *impl_;
    if (first < 0 || count < 0 || first + count > s.rows)
        throw engine::IoError(s.ctx.path + ": " + kDescriptorMatrix + ": rows " +
                              std::to_string(first) + ".." + std::to_string(first + count) +
                              " beyond its " + std::to_string(s.rows) + " rows");
    if (count == 0) return;
    auto spaces = select_rows(s.ctx, s.matrix, static_cast<hsize_t>(first),
                              static_cast<hsize_t>(count));  // see read_rows: clang 14
    const Hid &fspace = spaces.first, &mspace = spaces.second;
    s.ctx.call([&] {
        return H5Dread(s.matrix.ds.get(), H5T_NATIVE_FLOAT, mspace.get(), fspace.get(),
                       H5P_DEFAULT, out);
    }, kDescriptorMatrix, "read");
}

void write_descriptor_matrix(const std::string& path, std::span<const float> data,
                             int64_t dimension) {
    if (dimension <= 0 || data.size() % static_cast<size_t>(dimension) != 0)
        throw engine::InvalidInput(path + ": " + std::to_string(data.size()) +
                                   " descriptor values do not form rows of " +
                                   std::to_string(dimension));
    silence_hdf5();
    Ctx ctx;
    ctx.path = path;
    Hid file = checked(ctx, H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT),
                       H5Fclose, "", "create");
    const auto dim = static_cast<hsize_t>(dimension);
    Appendable a = create_appendable(ctx, file.get(), kDescriptorMatrix, H5T_IEEE_F32LE,
                                     H5T_NATIVE_FLOAT, dim, descriptor_chunk_rows(dim), false);
    append_rows(ctx, H5P_DEFAULT, a, data.data(), data.size() / dim);
    a = Appendable{};
    if (file.close() < 0) ctx.fail("", "close", errno);
}

}  // namespace voxsphere::io
