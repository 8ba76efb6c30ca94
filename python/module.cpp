// voxsphere._voxsphere: the engine for Python (pybind11). Thin bindings: the arrays in and out,
// the engine's errors as Python exceptions; the pipeline, the run, the store and the search
// are the command line's own functions (stages/, io/, apps/). The public API and its
// documentation are in python/voxsphere/__init__.py, which wraps these functions.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <mutex>
#include <oneapi/tbb/task_arena.h>
#include <string>
#include <vector>

#include "apps/analysis.h"
#include "apps/commands.h"
#include "apps/row_json.h"
#include "engine/config.h"
#include "engine/errors.h"
#include "io/image_io.h"
#include "io/run_store.h"
#include "io/store.h"
#include "stages/descriptor_space.h"
#include "stages/descriptors.h"
#include "stages/extract.h"
#include "stages/pipeline.h"
#include "stages/reconstruct.h"

namespace py = pybind11;
using namespace voxsphere;

namespace {

/// The Python exception classes (created in PYBIND11_MODULE).
struct Exceptions {
    py::object error, invalid_input, config_error, topology_error, io_error, numerical_error;
};
Exceptions& exceptions() {
    static Exceptions* e = new Exceptions();  // never destroyed: outlives the interpreter's end
    return *e;
}

/// Raises the Python exception of the engine error `e`, its message prefixed by `prefix`.
[[noreturn]] void raise(std::exception_ptr e, const std::string& prefix = "") {
    const Exceptions& x = exceptions();
    auto set = [&](const py::object& type, const char* what) {
        PyErr_SetString(type.ptr(), (prefix + what).c_str());
        throw py::error_already_set();
    };
    try {
        std::rethrow_exception(e);
    } catch (const engine::ConfigError& c) {
        set(x.config_error, c.what());
    } catch (const engine::InvalidInput& c) {
        set(x.invalid_input, c.what());
    } catch (const engine::TopologyError& c) {
        set(x.topology_error, c.what());
    } catch (const engine::IoError& c) {
        set(x.io_error, c.what());
    } catch (const engine::NumericalError& c) {
        set(x.numerical_error, c.what());
    } catch (const py::error_already_set&) {
        throw;
    } catch (const std::bad_alloc&) {
        throw;
    } catch (const std::exception& c) {
        set(x.error, c.what());
    }
    throw py::error_already_set();  // not reached
}

/// HDF5 (Debian's build) is not thread-safe: one run or store access of this module at a time.
std::mutex& hdf5_mutex() {
    static std::mutex m;
    return m;
}

engine::Config make_config(const std::string& file, const std::vector<std::string>& sets) {
    engine::Config c = file.empty() ? engine::Config{} : engine::load_config(file);
    for (const auto& s : sets) engine::apply_override(c, s);
    engine::validate(c);
    return c;
}

template <class T>
py::array_t<T> to_numpy(const std::vector<T>& v, py::ssize_t columns) {
    const auto rows = static_cast<py::ssize_t>(v.size()) / std::max<py::ssize_t>(columns, 1);
    py::array_t<T> a = columns > 0 ? py::array_t<T>({rows, columns})
                                   : py::array_t<T>(static_cast<py::ssize_t>(v.size()));
    if (!v.empty()) std::memcpy(a.mutable_data(), v.data(), v.size() * sizeof(T));
    return a;
}

py::tuple frame_tuple(const engine::ImageFrame& f) {
    return py::make_tuple(py::make_tuple(f.spacing[0], f.spacing[1], f.spacing[2]),
                          py::make_tuple(f.origin[0], f.origin[1], f.origin[2]),
                          to_numpy(std::vector<double>(f.direction.begin(), f.direction.end()), 3));
}

/// An object's arrays and figures; `row` is its index row (its metrics by inspect's names).
py::dict record_dict(const engine::ObjectRecord& rec, const io::IndexRow& row) {
    py::dict d;
    d["id"] = rec.id;
    d["label"] = rec.label;
    d["status"] = engine::to_string(rec.status);
    d["reason"] = rec.reason;
    d["failed_stage"] = rec.failed_stage;
    d["method"] = rec.method;
    d["method_reason"] = rec.method_reason;
    d["vertices"] = to_numpy(rec.surface.vertices, 3);
    d["triangles"] = to_numpy(rec.surface.triangles, 3);
    d["sphere"] = to_numpy(rec.sphere, 3);
    d["theta"] = to_numpy(rec.theta, 0);
    d["phi"] = to_numpy(rec.phi, 0);
    d["sh_degree"] = rec.sh_degree;
    d["coefficients"] = to_numpy(rec.coefficients, 3);
    d["normalized_coefficients"] = to_numpy(rec.normalized_coefficients, 3);
    d["descriptor"] = to_numpy(rec.descriptors, 0);
    d["frame"] = frame_tuple(rec.frame);
    d["metrics_json"] = apps::row_json(row, rec.timings).dump();
    return d;
}

/// An F-ordered 3-D numpy array (the Python side makes it one) as a label image.
engine::LabelImage image_from_numpy(const py::array& values, const std::vector<double>& spacing,
                                    const std::vector<double>& origin,
                                    const std::vector<double>& direction, int64_t max_voxels) {
    if (values.ndim() != 3)
        throw engine::InvalidInput("mask: " + std::to_string(values.ndim()) +
                                   "-D array; a 3-D array is needed");
    if (!(values.flags() & py::array::f_style))
        throw engine::InvalidInput("mask: not a Fortran-ordered array (voxsphere.parameterize "
                                   "converts it)");
    if (spacing.size() != 3 || origin.size() != 3 || direction.size() != 9)
        throw engine::InvalidInput("mask: spacing and origin need 3 values, direction 3x3");
    const auto kind = values.dtype().kind();
    const auto size = values.dtype().itemsize();
    io::ValueType type;
    if (kind == 'b' || (kind == 'u' && size == 1)) type = io::ValueType::u8;
    else if (kind == 'i' && size == 1) type = io::ValueType::i8;
    else if (kind == 'u' && size == 2) type = io::ValueType::u16;
    else if (kind == 'i' && size == 2) type = io::ValueType::i16;
    else if (kind == 'u' && size == 4) type = io::ValueType::u32;
    else if (kind == 'i' && size == 4) type = io::ValueType::i32;
    else if (kind == 'u' && size == 8) type = io::ValueType::u64;
    else if (kind == 'i' && size == 8) type = io::ValueType::i64;
    else if (kind == 'f' && size == 4) type = io::ValueType::f32;
    else if (kind == 'f' && size == 8) type = io::ValueType::f64;
    else
        throw engine::InvalidInput("mask: dtype " + std::string(py::str(values.dtype())) +
                                   "; a bool, integer or integer-valued float array is needed");
    engine::ImageFrame frame;
    for (size_t k = 0; k < 3; ++k) {
        frame.size[k] = static_cast<int64_t>(values.shape(static_cast<py::ssize_t>(k)));
        frame.spacing[k] = spacing[k];
        frame.origin[k] = origin[k];
    }
    std::copy(direction.begin(), direction.end(), frame.direction.begin());
    io::ReadOptions ro;
    ro.max_voxels = max_voxels;
    return io::label_image_from_values(values.data(), type, frame, "mask", ro);
}

/// Runs `body` on a TBB arena of `threads` workers (0: all cores) without the GIL.
template <class F>
void compute(int32_t threads, F&& body) {
    py::gil_scoped_release release;
    oneapi::tbb::task_arena arena(threads > 0 ? threads : oneapi::tbb::task_arena::automatic);
    arena.execute(body);
}

py::dict parameterize(const py::array& values, const std::vector<double>& spacing,
                      const std::vector<double>& origin, const std::vector<double>& direction,
                      int64_t label, const std::string& config_file,
                      const std::vector<std::string>& sets) {
    try {
        const engine::Config config = make_config(config_file, sets);
        if (label < 0)
            throw engine::InvalidInput("label " + std::to_string(label) +
                                       ": must be >= 0 (0 or None: every non-zero voxel)");
        const engine::LabelImage image =
            image_from_numpy(values, spacing, origin, direction, config.input.max_voxels);
        engine::ObjectRecord record;
        record.label = label;
        record.source = image.source;
        std::exception_ptr failure;
        compute(config.run.threads, [&] {
            try {
                const auto boxes = stages::label_boxes(image);
                const stages::LabelBox* box = nullptr;
                for (const auto& b : boxes)
                    if (b.label == label) box = &b;
                stages::run_pipeline(image, label, config, record, box);
                record.status = engine::ObjectStatus::done;
            } catch (...) {
                failure = std::current_exception();
            }
        });
        if (failure)
            raise(failure, record.failed_stage.empty() ? "" : record.failed_stage + ": ");
        return record_dict(record, io::index_row(record));
    } catch (const py::error_already_set&) {
        throw;
    } catch (...) {
        raise(std::current_exception());
    }
}

py::tuple reconstruct(const py::array_t<double, py::array::c_style | py::array::forcecast>& c,
                      int32_t fitted, int32_t degree, int32_t level) {
    try {
        const std::vector<double> coefficients(c.data(), c.data() + c.size());
        stages::Reconstruction r;
        {
            py::gil_scoped_release release;
            r = stages::reconstruct(coefficients, fitted, stages::icosphere(level), {degree});
        }
        return py::make_tuple(to_numpy(r.vertices, 3), to_numpy(r.triangles, 3));
    } catch (...) {
        raise(std::current_exception());
    }
}

py::dict run(const std::vector<std::string>& inputs, const std::string& out,
             const std::string& config_file, const std::vector<std::string>& sets,
             int32_t threads, const std::vector<int64_t>& labels, bool binary, bool overwrite) {
    apps::RunCounts counts;
    int code = apps::kExitOk;
    try {
        apps::RunRequest request;
        request.inputs = inputs;
        request.store = out;
        request.config = make_config(config_file, sets);
        if (threads < 0) throw engine::ConfigError("threads: must be >= 0 (0: all cores)");
        if (threads > 0) request.config.run.threads = threads;
        for (int64_t l : labels)
            if (l <= 0)
                throw engine::ConfigError("labels: '" + std::to_string(l) +
                                          "' is not a positive label");
        if (!labels.empty()) request.config.input.labels = labels;
        if (binary) request.config.input.binary = true;
        engine::validate(request.config);
        request.overwrite = overwrite;
        request.quiet = true;
        request.counts = &counts;
        {
            py::gil_scoped_release release;
            const std::lock_guard lock(hdf5_mutex());
            code = apps::run_command(request);
        }
        if (counts.error) std::rethrow_exception(counts.error);
    } catch (...) {
        raise(std::current_exception());
    }
    py::dict d;
    d["done"] = counts.done;
    d["failed"] = counts.failed;
    d["skipped"] = counts.skipped;
    d["skipped_failed"] = counts.skipped_failed;
    d["exit_code"] = code;
    d["seconds"] = counts.seconds;
    d["store"] = counts.store;
    return d;
}

/// A store opened for reading; every access holds hdf5_mutex (without the GIL while it waits).
class Store {
public:
    explicit Store(const std::string& path) : path_(path) {
        guarded([&] { reader_ = std::make_unique<io::StoreReader>(path); });
    }

    std::vector<std::string> ids() const {
        std::vector<std::string> out;
        for (const auto& r : reader_->index()) out.push_back(r.id);
        return out;
    }

    /// One JSON object per index row, inspect --json's fields (no stage timings).
    std::vector<std::string> rows_json() const {
        std::vector<std::string> out;
        for (const auto& r : reader_->index()) out.push_back(apps::row_json(r, {}).dump());
        return out;
    }

    py::dict object(const std::string& id) const {
        engine::ObjectRecord rec;
        guarded([&] { rec = reader_->read_object(id); });
        return record_dict(rec, reader_->index()[static_cast<size_t>(reader_->find(id))]);
    }

    py::tuple descriptors() const {
        std::vector<float> matrix;
        int64_t rows = 0, dim = 0;
        guarded([&] {
            const auto m = apps::open_descriptors(path_, *reader_);
            rows = m->rows();
            dim = m->dimension();
            matrix.resize(static_cast<size_t>(rows * dim));
            if (rows > 0) m->read(0, rows, matrix.data());
        });
        std::vector<std::string> ids;
        std::vector<float> kept;
        for (int64_t i = 0; i < rows; ++i) {
            const float* row = matrix.data() + i * dim;
            if (std::isnan(row[0])) continue;  // an object without descriptors (a failure)
            ids.push_back(reader_->index()[static_cast<size_t>(i)].id);
            kept.insert(kept.end(), row, row + dim);
        }
        py::array_t<float> a({static_cast<py::ssize_t>(ids.size()), static_cast<py::ssize_t>(dim)});
        if (!kept.empty()) std::memcpy(a.mutable_data(), kept.data(), kept.size() * sizeof(float));
        return py::make_tuple(ids, a);
    }

    py::list query_id(const std::string& id, int32_t k, const std::string& metric,
                      bool mirror, int32_t refine) const {
        return neighbours(
            k, metric, mirror, refine,
            [&](const io::DescriptorMatrixReader& m) {
                return apps::stored_descriptor(path_, *reader_, m, id);
            },
            [&] { return reader_->read_object(id); }, id);
    }

    /// The descriptor of stored object `id` under the store's config with `settings` applied
    /// (`descriptors.kind=...`), computed by the pipeline's descriptors stage from the stored
    /// surface and coefficients, and the diagonals of its 8 sign patterns (8 × D; all ones for
    /// kinds without patterns).
    py::tuple describe(const std::string& id, const std::vector<std::string>& settings) const {
        std::vector<double> d;
        std::vector<float> factors;
        guarded([&] {
            engine::Config config =
                engine::parse_config(reader_->config_toml(), path_ + ": stored config");
            for (const auto& s : settings) engine::apply_override(config, s);
            engine::validate(config);
            engine::ObjectRecord rec = reader_->read_object(id);
            if (rec.status != engine::ObjectStatus::done)
                throw engine::InvalidInput(path_ + ": object '" + id + "' is not done");
            const auto options = stages::descriptor_options(config);
            stages::describe_object(rec, options);
            d.assign(rec.descriptors.begin(), rec.descriptors.end());
            for (int32_t p = 0; p < 8; ++p) {
                const auto f = stages::pattern_factors(options, p);
                factors.insert(factors.end(), f.begin(), f.end());
            }
        });
        py::array_t<double> a(static_cast<py::ssize_t>(d.size()));
        if (!d.empty()) std::memcpy(a.mutable_data(), d.data(), d.size() * sizeof(double));
        py::array_t<float> f({py::ssize_t{8}, static_cast<py::ssize_t>(d.size())});
        if (!factors.empty())
            std::memcpy(f.mutable_data(), factors.data(), factors.size() * sizeof(float));
        return py::make_tuple(a, f);
    }

    py::list query_mask(const py::array& values, const std::vector<double>& spacing,
                        const std::vector<double>& origin, const std::vector<double>& direction,
                        int64_t label, int32_t k, const std::string& metric, bool mirror,
                        int32_t refine) const {
        engine::LabelImage image;
        try {
            image = image_from_numpy(values, spacing, origin, direction, 0);
        } catch (...) {
            raise(std::current_exception());
        }
        engine::ObjectRecord record;
        return neighbours(
            k, metric, mirror, refine,
            [&](const io::DescriptorMatrixReader&) {
                record = apps::image_record(image, label, *reader_, path_, "mask");
                return record.descriptors;
            },
            [&] { return record; }, "mask");
    }

    py::list stats(const std::string& group_by, int32_t level) const {
        std::vector<apps::GroupMean> means;
        guarded([&] { means = apps::group_means(*reader_, path_, group_by, level); });
        py::list out;
        for (const auto& g : means) {
            py::dict d;
            d["group"] = g.group;
            d["ids"] = g.ids;
            d["degree"] = g.degree;
            d["coefficients"] = to_numpy(g.coefficients, 3);
            d["mean_volume"] = g.mean.volume;
            d["mean_area"] = g.mean.area;
            d["vertices"] = to_numpy(g.mean.vertices, 3);
            d["triangles"] = to_numpy(g.mean.triangles, 3);
            out.append(d);
        }
        return out;
    }

    std::string config_toml() const { return reader_->config_toml(); }
    std::string software_version() const { return reader_->software_version(); }
    int64_t pending_parts() const {
        int64_t n = 0;
        guarded([&] {
            n = static_cast<int64_t>(io::pending_parts(path_, reader_->generation()).size());
        });
        return n;
    }

private:
    template <class F>
    void guarded(F&& body) const {
        std::exception_ptr failure;
        {
            py::gil_scoped_release release;
            const std::lock_guard lock(hdf5_mutex());
            try {
                body();
            } catch (...) {
                failure = std::current_exception();
            }
        }
        if (failure) raise(failure);
    }

    /// query_of(matrix): the query's descriptor; record_of(): its record (for refine).
    template <class Q, class R>
    py::list neighbours(int32_t k, const std::string& metric, bool mirror, int32_t refine,
                        Q&& query_of, R&& record_of, const std::string& name) const {
        std::vector<stages::Neighbor> found;
        guarded([&] {
            if (k < 1) throw engine::InvalidInput("k: must be >= 1");
            const stages::Metric m = apps::parse_metric(metric);
            const auto matrix = apps::open_descriptors(path_, *reader_);
            const std::vector<float> query = query_of(*matrix);
            apps::check_dimension(query, name, *matrix);
            const auto space = apps::search_space(*reader_, path_, mirror);
            if (refine < 0) throw engine::InvalidInput("refine: must be >= 0");
            if (refine > 0 && m != stages::Metric::l2)
                throw engine::InvalidInput("refine: for metric l2");
            found = apps::space_neighbors(*matrix, query, std::max(k, refine), m, space);
            if (refine > 0) {
                const stages::RefineOptions ro;
                found = apps::refine_neighbors(
                    *reader_, *matrix, query,
                    apps::refine_coefficients(record_of(), ro.degree),
                    std::move(found), space, ro);
            }
            if (found.size() > static_cast<size_t>(k)) found.resize(static_cast<size_t>(k));
        });
        py::list out;
        for (const auto& n : found)
            out.append(py::make_tuple(reader_->index()[static_cast<size_t>(n.row)].id, n.distance));
        return out;
    }

    std::string path_;
    std::unique_ptr<io::StoreReader> reader_;
};

py::object new_exception(py::module_& m, const char* name, const char* doc, py::handle bases) {
    const std::string qualified = std::string("voxsphere.") + name;
    py::object type = py::reinterpret_steal<py::object>(
        PyErr_NewExceptionWithDoc(qualified.c_str(), doc, bases.ptr(), nullptr));
    if (!type) throw py::error_already_set();
    m.attr(name) = type;
    return type;
}

}  // namespace

PYBIND11_MODULE(_voxsphere, m) {
    m.doc() = "The compiled core of the voxsphere package (use the voxsphere package itself).";
    m.attr("__version__") = VOXSPHERE_VERSION;
    Exceptions& x = exceptions();
    x.error = new_exception(m, "Error", "Base class of voxsphere's errors.", PyExc_Exception);
    const py::tuple value_error = py::make_tuple(x.error, py::handle(PyExc_ValueError));
    x.invalid_input = new_exception(
        m, "InvalidInput",
        "Input that cannot be processed (not 3-D, NaN spacing, empty mask, bad label).",
        value_error);
    x.config_error = new_exception(
        m, "ConfigError", "A configuration key or value that is unknown or out of range.",
        value_error);
    x.topology_error = new_exception(
        m, "TopologyError",
        "The object's surface is not a closed, connected, orientable genus-0 2-manifold.",
        x.error);
    x.io_error = new_exception(m, "IoError",
                               "A file that cannot be read or written (missing, not a store).",
                               x.error);
    x.numerical_error = new_exception(
        m, "NumericalError",
        "A numerical stage that could not produce a usable result (e.g. flips left).", x.error);

    m.def("_parameterize", &parameterize, py::arg("values"), py::arg("spacing"),
          py::arg("origin"), py::arg("direction"), py::arg("label"), py::arg("config_file"),
          py::arg("sets"));
    m.def("_reconstruct", &reconstruct, py::arg("coefficients"), py::arg("fitted"),
          py::arg("degree"), py::arg("level"));
    m.def("_run", &run, py::arg("inputs"), py::arg("out"), py::arg("config_file"),
          py::arg("sets"), py::arg("threads"), py::arg("labels"), py::arg("binary"),
          py::arg("overwrite"));
    m.def("_default_config", [] { return engine::to_toml(engine::Config{}); });
    py::class_<Store>(m, "_Store")
        .def(py::init<const std::string&>(), py::arg("path"))
        .def("ids", &Store::ids)
        .def("rows_json", &Store::rows_json)
        .def("object", &Store::object, py::arg("id"))
        .def("descriptors", &Store::descriptors)
        .def("query_id", &Store::query_id, py::arg("id"), py::arg("k"), py::arg("metric"),
             py::arg("mirror"), py::arg("refine"))
        .def("describe", &Store::describe, py::arg("id"), py::arg("settings"))
        .def("query_mask", &Store::query_mask, py::arg("values"), py::arg("spacing"),
             py::arg("origin"), py::arg("direction"), py::arg("label"), py::arg("k"),
             py::arg("metric"), py::arg("mirror"), py::arg("refine"))
        .def("stats", &Store::stats, py::arg("group_by"), py::arg("level"))
        .def("config_toml", &Store::config_toml)
        .def("software_version", &Store::software_version)
        .def("pending_parts", &Store::pending_parts);
}
