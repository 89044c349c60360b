// mpirl/nn/serialize.hpp
// Network files: one network (and optionally its optimiser) per file, in the
// versioned, checksummed archive format of core/serialize.hpp.
#pragma once

#include <filesystem>
#include <string_view>

#include "mpirl/core/serialize.hpp"

namespace mpirl::nn {

/// Magic and current version of network files.
inline constexpr std::string_view kNetworkMagic = "MPIRLNET";
inline constexpr std::uint32_t kNetworkFormatVersion = 1;

namespace detail {

template <class T>
concept Saveable = requires(const T& t, T& m, ArchiveWriter& w, ArchiveReader& r, std::string_view p) {
    t.save(w, p);
    m.load(r, p);
};

}  // namespace detail

/// Writes `net` (anything with save(ArchiveWriter&, prefix): Mlp, Linear
/// heads, DiagGaussian...) to `path` atomically, under the record prefix "net".
template <detail::Saveable Net>
void save_network(const std::filesystem::path& path, const Net& net) {
    ArchiveWriter w;
    net.save(w, "net");
    w.save(path, kNetworkMagic, kNetworkFormatVersion);
}

/// Network and optimiser state in one file (a resumable checkpoint).
template <detail::Saveable Net, detail::Saveable Opt>
void save_network(const std::filesystem::path& path, const Net& net, const Opt& opt) {
    ArchiveWriter w;
    net.save(w, "net");
    opt.save(w, "optimizer");
    w.save(path, kNetworkMagic, kNetworkFormatVersion);
}

/// Reads a file written by save_network(path, net) into `net`, which must
/// have the architecture stored in the file. FormatError for a wrong magic
/// or version, a truncated or corrupted file, an architecture or scalar-type
/// mismatch, a non-finite value or trailing records; IoError if the file
/// cannot be opened. `net` is unchanged when an error is thrown.
template <detail::Saveable Net>
void load_network(const std::filesystem::path& path, Net& net) try {
    ArchiveReader r(path, kNetworkMagic, 1, kNetworkFormatVersion);
    Net tmp = net;
    tmp.load(r, "net");
    r.expect_end();
    net = std::move(tmp);
} catch (...) {
    mpirl::detail::rethrow_as_file_error(path.string());
}

/// Reads a checkpoint written by save_network(path, net, opt). Both objects
/// are unchanged when an error is thrown.
template <detail::Saveable Net, detail::Saveable Opt>
void load_network(const std::filesystem::path& path, Net& net, Opt& opt) try {
    ArchiveReader r(path, kNetworkMagic, 1, kNetworkFormatVersion);
    Net tmp_net = net;
    Opt tmp_opt = opt;
    tmp_net.load(r, "net");
    tmp_opt.load(r, "optimizer");
    r.expect_end();
    net = std::move(tmp_net);
    opt = std::move(tmp_opt);
} catch (...) {
    mpirl::detail::rethrow_as_file_error(path.string());
}

}  // namespace mpirl::nn
