#include "progress_bar.h"

#include <unistd.h>

#include <algorithm>
#include <cstdio>

namespace feeler::cli {

ProgressBar::ProgressBar(std::string label, bool enabled)
    : label_(std::move(label)), enabled_(enabled) {
  start_ = last_ = std::chrono::steady_clock::now();
}

ProgressBar::~ProgressBar() { Done(); }

bool ProgressBar::IsTerminal() { return isatty(fileno(stderr)) == 1; }

void ProgressBar::Update(double fraction) {
  if (!enabled_ || done_) return;
  const auto now = std::chrono::steady_clock::now();
  if (fraction < 1.0 && now - last_ < std::chrono::milliseconds(100)) return;
  last_ = now;
  fraction = std::clamp(fraction, 0.0, 1.0);
  const int width = 30;
  const int filled = static_cast<int>(fraction * width + 0.5);
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  std::fprintf(stderr, "\r%s [%.*s%*s] %3.0f%% %5.1fs", label_.c_str(), filled,
               "##############################", width - filled, "", fraction * 100.0,
               elapsed);
  std::fflush(stderr);
}

void ProgressBar::Done() {
  if (!enabled_ || done_) return;
  Update(1.0);
  std::fputc('\n', stderr);
  done_ = true;
}

}  // namespace feeler::cli
