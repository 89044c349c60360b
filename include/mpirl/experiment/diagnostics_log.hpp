// mpirl/experiment/diagnostics_log.hpp
// Per-iteration diagnostics of a run (reward terms, discriminator accuracy,
// PPO's KL, phase times, ...): one row per iteration, one column per key,
// written as diagnostics.csv next to the curve (an empty cell: not reported
// in that iteration). A resumed run keeps the rows up to its checkpoint.
#pragma once

#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "mpirl/core/file.hpp"
#include "mpirl/core/types.hpp"

namespace mpirl::experiment {

struct DiagnosticsLog {
    std::vector<std::pair<Index, std::map<std::string, double>>> rows;  // env steps, values
    std::set<std::string> keys;

    void add(Index env_steps, const std::map<std::string, double>& d) {
        rows.emplace_back(env_steps, d);
        for (const auto& [k, v] : d) keys.insert(k);
    }
    void write(const std::filesystem::path& path) const {
        std::ostringstream o;
        o.precision(8);
        o << "env_steps";
        for (const auto& k : keys) o << ',' << k;
        o << '\n';
        for (const auto& [steps, d] : rows) {
            o << steps;
            for (const auto& k : keys) {
                o << ',';
                auto it = d.find(k);
                if (it != d.end()) o << it->second;
            }
            o << '\n';
        }
        write_file_atomic(path, o.str());
    }
    /// Reads a log written by write(), keeping rows up to `max_steps`; an
    /// unreadable file is ignored (the log restarts).
    void read(const std::filesystem::path& path, Index max_steps) {
        rows.clear();
        keys.clear();
        std::ifstream in(path);
        std::string line;
        if (!std::getline(in, line)) return;
        std::vector<std::string> header;
        {
            std::stringstream ss(line);
            std::string cell;
            while (std::getline(ss, cell, ',')) header.push_back(cell);
        }
        if (header.empty() || header[0] != "env_steps") return;
        while (std::getline(in, line)) {
            std::vector<std::string> cells;
            std::stringstream ss(line);
            std::string cell;
            while (std::getline(ss, cell, ',')) cells.push_back(cell);
            if (cells.empty()) continue;
            try {
                const Index steps = std::stol(cells[0]);
                if (steps > max_steps) break;
                std::map<std::string, double> d;
                for (std::size_t k = 1; k < cells.size() && k < header.size(); ++k)
                    if (!cells[k].empty()) d[header[k]] = std::stod(cells[k]);
                add(steps, d);
            } catch (const std::exception&) {
                rows.clear();
                keys.clear();
                return;
            }
        }
    }
};

}  // namespace mpirl::experiment
