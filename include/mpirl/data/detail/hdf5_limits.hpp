// mpirl/data/detail/hdf5_limits.hpp
// DemoFileLimits, part of the public API of data/hdf5.hpp (which includes
// this header): kept here because the dataset checks of hdf5_io.hpp use it.
#pragma once

#include <cstdint>

namespace mpirl::data {

/// What load_demos accepts from a file before it allocates anything.
struct DemoFileLimits {
    /// Largest extent of a dataset (steps, dims): far above any demo file;
    /// it keeps T + 1 and every byte count derived from extents exact.
    static constexpr std::uint64_t max_extent = (std::uint64_t{1} << 31) - 1;
    /// A dataset's declared bytes may exceed the file's size only through
    /// compression; deflate, the strongest filter HDF5 ships, stays under
    /// 1032:1. A dataset declaring more is corrupt, whatever its filters.
    static constexpr std::uintmax_t max_expansion = 1032;
};

}  // namespace mpirl::data
