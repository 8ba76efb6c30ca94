#pragma once
/// Error hierarchy of voxsphere (STYLE.md): messages name the file, the object and the reason.
#include <stdexcept>
#include <string>

namespace voxsphere::engine {

/// Input that cannot be processed: wrong pixel type, empty mask, NaN spacing, bad label list.
class InvalidInput : public std::invalid_argument {
public:
    using std::invalid_argument::invalid_argument;
};

/// A file that cannot be read or written (missing, truncated, unwritable, not a store).
class IoError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

/// A configuration key or value that is unknown or out of range.
class ConfigError : public std::invalid_argument {
public:
    using std::invalid_argument::invalid_argument;
};

/// The object's surface is not a closed, connected, orientable genus-0 2-manifold.
class TopologyError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

/// A numerical stage that could not produce a usable result (singular system, no convergence).
class NumericalError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

}  // namespace voxsphere::engine
