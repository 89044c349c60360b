// mpirl/eval/csv.hpp
// A small CSV writer for learning curves and logs: a header, then rows
// flushed whole, so a killed run leaves a valid prefix of the file.
#pragma once

#include <cerrno>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <iomanip>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/file.hpp"

namespace mpirl::eval {

class CsvWriter {
public:
    /// Creates (or truncates) `path` and writes the header. With `append`,
    /// an existing file whose header matches is continued instead (resume).
    CsvWriter(const std::filesystem::path& path, std::vector<std::string> columns, bool append = false)
        : path_(path), columns_(std::move(columns)) {
        if (columns_.empty()) throw InvalidArgument("CsvWriter: no columns");
        const std::string header = join(columns_);
        if (append && std::filesystem::exists(path)) {
            std::ifstream in(path);
            std::string first;
            std::getline(in, first);
            if (first != header)
                throw FormatError(path.string() + ": existing CSV header '" + first + "' does not match '" + header + "'");
            out_.open(path, std::ios::app);
        } else {
            out_.open(path, std::ios::trunc);
            if (out_) out_ << header << '\n' << std::flush;
        }
        if (!out_) throw IoError("cannot open '" + path.string() + "' for writing" + mpirl::detail::os_reason(errno));
    }

    /// Writes one row; the number of values must match the header.
    void row(const std::vector<double>& values) {
        if (values.size() != columns_.size())
            throw ShapeError("CsvWriter::row: " + std::to_string(values.size()) + " values for " +
                             std::to_string(columns_.size()) + " columns of '" + path_.string() + "'");
        std::ostringstream line;
        line << std::setprecision(std::numeric_limits<double>::max_digits10);
        for (std::size_t i = 0; i < values.size(); ++i) line << (i ? "," : "") << values[i];
        errno = 0;
        out_ << line.str() << '\n' << std::flush;
        // The stream keeps no reason; the failed write(2) left it in errno.
        if (!out_) throw IoError("failed writing '" + path_.string() + "'" + mpirl::detail::os_reason(errno));
    }
    void row(std::initializer_list<double> values) { row(std::vector<double>(values)); }

    const std::filesystem::path& path() const { return path_; }

private:
    static std::string join(const std::vector<std::string>& cols) {
        std::string s;
        for (std::size_t i = 0; i < cols.size(); ++i) {
            if (cols[i].find_first_of(",\n\"") != std::string::npos)
                throw InvalidArgument("CsvWriter: column name '" + cols[i] + "' contains a comma, quote or newline");
            s += (i ? "," : "") + cols[i];
        }
        return s;
    }

    std::filesystem::path path_;
    std::vector<std::string> columns_;
    std::ofstream out_;
};

/// Reads a numeric CSV written by CsvWriter: header names and rows.
struct CsvTable {
    std::vector<std::string> columns;
    std::vector<std::vector<double>> rows;

    /// Index of a column by name (InvalidArgument if absent).
    std::size_t column(const std::string& name) const {
        for (std::size_t i = 0; i < columns.size(); ++i)
            if (columns[i] == name) return i;
        throw InvalidArgument("CSV has no column '" + name + "'");
    }
};

inline CsvTable read_csv(const std::filesystem::path& path) {
    std::ifstream in(path);
    if (!in) throw IoError("cannot open '" + path.string() + "' for reading");
    CsvTable t;
    std::string line;
    if (!std::getline(in, line) || line.empty()) throw FormatError(path.string() + ": empty CSV (no header)");
    {
        std::stringstream ss(line);
        std::string cell;
        while (std::getline(ss, cell, ',')) t.columns.push_back(cell);
    }
    std::size_t lineno = 1;
    while (std::getline(in, line)) {
        ++lineno;
        if (line.empty()) continue;
        std::vector<double> row;
        std::stringstream ss(line);
        std::string cell;
        while (std::getline(ss, cell, ',')) {
            std::size_t used = 0;
            double v;
            try {
                v = std::stod(cell, &used);
            } catch (const std::exception&) {
                throw FormatError(path.string() + ": line " + std::to_string(lineno) + ": '" + cell + "' is not a number");
            }
            if (used != cell.size())
                throw FormatError(path.string() + ": line " + std::to_string(lineno) + ": '" + cell + "' is not a number");
            row.push_back(v);
        }
        if (row.size() != t.columns.size())
            throw FormatError(path.string() + ": line " + std::to_string(lineno) + " has " + std::to_string(row.size()) +
                              " values for " + std::to_string(t.columns.size()) + " columns (truncated?)");
        t.rows.push_back(std::move(row));
    }
    return t;
}

}  // namespace mpirl::eval
