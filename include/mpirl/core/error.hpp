// mpirl/core/error.hpp
// The exception hierarchy: every invalid argument, malformed file or
// non-finite value the library detects is reported as an mpirl::Error.
#pragma once

#include <exception>
#include <new>
#include <stdexcept>
#include <string>

namespace mpirl {

/// Base of every exception mpirl throws on its own account.
class Error : public std::runtime_error {
public:
    explicit Error(const std::string& what) : std::runtime_error(what) {}
};

/// A bad option value or argument (negative size, unknown name...).
class InvalidArgument : public Error {
public:
    explicit InvalidArgument(const std::string& what) : Error(what) {}
};

/// A matrix or vector with the wrong number of rows or columns.
class ShapeError : public InvalidArgument {
public:
    explicit ShapeError(const std::string& what) : InvalidArgument(what) {}
};

/// A NaN or infinity where a finite number is required (observation, loss,
/// parameter, stored value).
class NumericError : public Error {
public:
    explicit NumericError(const std::string& what) : Error(what) {}
};

/// A file that cannot be opened, read or written.
class IoError : public Error {
public:
    explicit IoError(const std::string& what) : Error(what) {}
};

/// A file that opens but is not what it should be: wrong magic or version,
/// truncated, inconsistent shapes, foreign content.
class FormatError : public IoError {
public:
    explicit FormatError(const std::string& what) : IoError(what) {}
};

/// A method called in a state where it cannot work (e.g. backward before
/// forward, evaluating an empty dataset).
class StateError : public Error {
public:
    explicit StateError(const std::string& what) : Error(what) {}
};

namespace detail {

/// Inside a catch block of a loader: rethrows an mpirl::Error unchanged and
/// turns a standard exception (bad_alloc, length_error, out_of_range...)
/// into an mpirl error naming the file, so no std:: exception escapes a load
/// with the file's name lost. Anything else propagates as it is.
[[noreturn]] inline void rethrow_as_file_error(const std::string& file) {
    try {
        throw;
    } catch (const Error&) {
        throw;
    } catch (const std::bad_alloc&) {
        throw IoError(file + ": not enough memory to load it");
    } catch (const std::exception& e) {
        throw FormatError(file + ": cannot be loaded (" + std::string(e.what()) + ")");
    }
}

}  // namespace detail

}  // namespace mpirl
