// mpirl/data/detail/hdf5_types.hpp
// The mapping of demo-file values to HDF5 types: float/double in memory and
// on disk, h5py's bool enum, variable-length UTF-8 strings.
#pragma once

#include <hdf5.h>

#include <cstdint>
#include <type_traits>

#include "mpirl/core/error.hpp"
#include "mpirl/data/detail/hdf5_handles.hpp"

namespace mpirl::data::detail::h5 {

template <class S>
hid_t native_float() {
    static_assert(std::is_same_v<S, float> || std::is_same_v<S, double>, "demo files hold float or double data");
    return std::is_same_v<S, float> ? H5T_NATIVE_FLOAT : H5T_NATIVE_DOUBLE;
}
template <class S>
hid_t file_float() {
    return std::is_same_v<S, float> ? H5T_IEEE_F32LE : H5T_IEEE_F64LE;
}

/// h5py's representation of numpy bool: an 8-bit enum FALSE=0, TRUE=1.
inline Id bool_type() {
    Id t(H5Tenum_create(H5T_NATIVE_INT8), H5Tclose);
    if (!t) throw IoError("HDF5: cannot create the bool type" + last_error());
    std::int8_t v = 0;
    H5Tenum_insert(t.get(), "FALSE", &v);
    v = 1;
    H5Tenum_insert(t.get(), "TRUE", &v);
    return t;
}

inline Id vlen_string_type() {
    Id t(H5Tcopy(H5T_C_S1), H5Tclose);
    if (!t || H5Tset_size(t.get(), H5T_VARIABLE) < 0 || H5Tset_cset(t.get(), H5T_CSET_UTF8) < 0)
        throw IoError("HDF5: cannot create the string type" + last_error());
    return t;
}

}  // namespace mpirl::data::detail::h5
