// Small text files (keys, key lists, JSON): read whole, errors that name the file.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

#include "raf/result.hpp"

namespace raf {

// The whole file; NotFound "<file>: cannot open file" when it cannot be read.
Result<std::string> read_text_file(const std::filesystem::path& file);

// `text` without leading and trailing spaces, tabs and line ends.
std::string trim(std::string_view text);

}  // namespace raf
