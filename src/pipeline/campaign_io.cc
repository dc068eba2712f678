#include "campaign_io.h"

#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <sstream>
#include <thread>

#include "feeler/common/error.h"

namespace feeler::pipeline {

bool WriteFileAtomically(const std::string& path, const std::string& text,
                         std::string* error) {
  // Unique per process and thread: shards and workers may write the same
  // file (plan.json) at once.
  std::ostringstream tmp;
  tmp << path << ".tmp." << getpid() << "."
      << std::hash<std::thread::id>()(std::this_thread::get_id());
  {
    std::ofstream out(tmp.str(), std::ios::binary | std::ios::trunc);
    out << text;
    out.flush();
    if (!out) {
      std::remove(tmp.str().c_str());
      return common::Fail(error, tmp.str() + ": cannot write");
    }
  }
  if (std::rename(tmp.str().c_str(), path.c_str()) != 0) {
    std::remove(tmp.str().c_str());
    return common::Fail(error, path + ": cannot rename the temporary file into place");
  }
  return true;
}

}  // namespace feeler::pipeline
