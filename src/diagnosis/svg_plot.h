// Inline SVG panels against log f for report.html (the residual spectra, the
// Bode overlay of bench logs).
#pragma once

#include <sstream>

namespace feeler::diagnosis {

struct LogFrequencyPlot {
  double width = 720, height = 220;                     ///< The panel (px).
  double left = 60, right = 10, top = 10, bottom = 30;  ///< Margins (px).
  double log_f0 = 0.0, log_f1 = 1.0;  ///< The axis: log10 of its ends (Hz).
  double lo = 0.0, hi = 1.0;          ///< The value axis.
  double X(double f_hz) const;
  double Y(double value) const;
  /// Writes the <svg> element's start, the frame and the grid at 1 … 9 ×
  /// 10^d Hz (labelled at 1, 2 and 5), and the f axis' label.
  void Open(std::ostringstream* h) const;
};

}  // namespace feeler::diagnosis
