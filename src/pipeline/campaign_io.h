// File helpers shared by the campaign runner and merger (private to pipeline).
#pragma once

#include <string>

namespace feeler::pipeline {

/// Writes `text` to `path` through a temporary file in the same directory and
/// a rename, so that a reader (another shard, the merge, a resumed campaign)
/// sees the old file or the whole new one, never a part. False with an error.
bool WriteFileAtomically(const std::string& path, const std::string& text,
                         std::string* error);

}  // namespace feeler::pipeline
