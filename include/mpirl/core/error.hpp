// mpirl/core/error.hpp
// The exception hierarchy: every invalid argument, malformed file or
// non-finite value the library detects is reported as an mpirl::Error.
#pragma once

#include <cstdint>
#include <exception>
#include <initializer_list>
#include <new>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>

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

/// The checks of an options struct's validate(). Each failed check throws
/// InvalidArgument("<options>: <field> must ... (got <value>)"), so the
/// message names the one field at fault and what it was:
///
///     const ConfigCheck c{"GailConfig"};
///     c.require(f >= 0.0 && f <= 1.0, "multitask_negative_fraction must lie in [0, 1]", f);
///     c.at_least(1, {{"disc_batch", disc_batch}, {"policy_buffer", policy_buffer}});
class ConfigCheck {
public:
    explicit ConfigCheck(std::string_view options) : options_(options) {}

    /// Throws "<options>: <rule> (got <value>)" unless `ok`.
    template <class T>
    const ConfigCheck& require(bool ok, std::string_view rule, const T& value) const {
        if (!ok) {
            std::ostringstream msg;
            msg << options_ << ": " << rule << " (got " << value << ")";
            throw InvalidArgument(msg.str());
        }
        return *this;
    }

    /// Throws for the first listed field below `min`.
    const ConfigCheck& at_least(std::int64_t min,
                                std::initializer_list<std::pair<std::string_view, std::int64_t>> fields) const {
        for (const auto& [name, value] : fields)
            require(value >= min, std::string(name) + " must be >= " + std::to_string(min), value);
        return *this;
    }

private:
    std::string_view options_;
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
