// Figures for reports: x-y plots and image strips of a flap cycle, each written as an SVG and a
// PNG drawn by the same cairo code, so the two files show the same picture.
//
// Plain data in: nothing here knows the simulator or the GA. Sizes are in pixels (the SVG is
// written in CSS px, 1 px = 1/96 in, so it opens at the same size as the PNG); plot data are in
// whatever unit the caller puts in the axis labels; strip geometry is in metres.
//
// Why cairo and not a packaged plotting library: Debian's candidates for C++ (PLplot, or
// gnuplot driven through a pipe) would replace the drawing but not the tests that pin it to the
// pixel (PlotLayout, read back from the PNG), and the four things issue 16 asked of the figures
// (a legend column beside the plot, whole-number generation ticks, error bars, the strip's key)
// took about 150 lines here; a pipe to gnuplot would also make every report depend on a program
// and its fonts at run time.
//
// Writes are atomic per file: both pictures are rendered to <stem>.svg.tmp and <stem>.png.tmp
// first and renamed over <stem>.svg and <stem>.png only when both are complete, so a failed
// write leaves any earlier files whole and no .tmp file behind.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace orni::app {

// A colour, each channel in [0, 1].
struct Rgb {
  double r = 0, g = 0, b = 0;
};

// The Okabe-Ito colour-blind-safe palette, reordered so that the first colours are the most
// distinct on white: blue, vermillion, bluish green, reddish purple, orange, sky blue, black,
// yellow. Any index is valid: it wraps (negative indices too).
Rgb palette_colour(int index);

struct Series {
  enum class Style {
    points,  // a filled circle of radius 2 px at each point
    line     // a 1.5 px polyline; a non-finite point breaks it (and a lone point is a dot)
  };
  std::string label;          // legend text; a series with an empty label has no legend entry
  std::vector<double> x, y;   // same length, else write_figure throws std::invalid_argument
  // Error bars: empty, or one half-height per point (y +- y_err[i], a vertical bar with caps in
  // the series colour; a non-finite or negative one draws none). Counted in the axis range.
  std::vector<double> y_err;
  Style style = Style::line;
  std::optional<Rgb> colour;  // default: palette_colour(index of the series in the figure)
};

// A closed data interval [first, second], first < second.
using Range = std::pair<double, double>;

struct Figure {
  std::string title, x_label, y_label;  // labels carry units, e.g. "time (s)"
  std::vector<Series> series;           // drawn in order, later series on top
  // Fixed axis ranges. Without one, the axis spans the finite data plus 4 % of its span on each
  // side (a single value v gets v +- 5 % of |v|, or +-0.5 for 0; no data gets [0, 1]).
  std::optional<Range> x_range, y_range;
  // The x axis counts whole things (generations): its ticks are whole numbers, step >= 1.
  bool x_whole = false;
  int width_px = 800, height_px = 500;  // each in [160, 10000], else std::invalid_argument
};

// Tick marks at the integer multiples of one "nice" step (1, 2 or 5 x 10^k) inside [lo, hi].
// The step is the smallest nice value >= (hi - lo) / target, so there are at most target + 1
// ticks. Values are computed as (integer) x 10^k or (integer) / 10^-k, so a tick that is a short
// decimal is exactly the double nearest that decimal (0.6, not 0.6000000000000001), and a tick
// at zero is +0. Returns no ticks (step 0) unless lo < hi are finite and target >= 1.
struct Ticks {
  double step = 0;
  std::vector<double> values;  // ascending
};
// With min_step > 0 the step is at least that (min_step 1: whole numbers only).
Ticks nice_ticks(double lo, double hi, int target = 5, double min_step = 0);

// Where write_figure puts things, exposed so tests (and callers placing annotations) can map
// data to pixels. Pixel coordinates are from the image's top-left corner, y down; the pixel
// (i, j) covers [i, i+1) x [j, j+1). The plot area is [left_px, right_px] x [top_px, bottom_px]
// (integers); data outside it is clipped. The frame around it is drawn just outside it.
// Margins: the title band is 40 px (16 px without a title), the right margin 20 px (more if the
// last x tick label needs it), the bottom 53 px (30 px without an x label), and the left margin
// fits the widest y tick label and the rotated y label.
struct PlotLayout {
  double left_px = 0, top_px = 0, right_px = 0, bottom_px = 0;
  // The legend's box, right of the plot area and outside it (never over data): x0, y0, w, h;
  // w = 0 when there is no legend (fewer than two labelled series).
  double legend_x_px = 0, legend_y_px = 0, legend_w_px = 0, legend_h_px = 0;
  Range x{0, 1}, y{0, 1};  // the data ranges mapped onto the plot area
  Ticks x_ticks, y_ticks;
  bool has_data = false;   // false: no finite point, the plot says "no data"
  double to_px_x(double x) const;  // x.first -> left_px, x.second -> right_px
  double to_px_y(double y) const;  // y.first -> bottom_px, y.second -> top_px
};
// Validates the figure (std::invalid_argument naming the problem) and lays it out.
PlotLayout layout_figure(const Figure& fig);

// Writes <stem>.svg and <stem>.png (stem is a path without extension; its directory must exist).
// Non-finite points are skipped. A figure without finite points still gets axes and a "no data"
// note. A legend lists the labelled series when there are two or more, in its own column right
// of the plot area (PlotLayout::legend_*), so it never covers data. Throws std::invalid_argument for a malformed figure (see above) and std::runtime_error
// with a one-line message naming the file if a file cannot be written.
void write_figure(const Figure& fig, const std::string& stem);

// ---- Heat map of a grid (a repertoire's map) ------------------------------------------------

// A grid of cols x rows cells over the data ranges x and y (equal cells), each a value or NaN
// (an empty cell, drawn light grey), coloured by a viridis-like scale (heat_colour) over
// `colour_range` (default: the finite values' min..max), with a colour bar on the right.
struct HeatMap {
  std::string title, x_label, y_label, colour_label;
  int cols = 1, rows = 1;
  std::vector<double> values;  // rows x cols, row-major, row 0 at the bottom (y.first)
  Range x{0, 1}, y{0, 1};
  std::optional<Range> colour_range;
  int width_px = 760, height_px = 560;  // each in [240, 10000]
};
// The colour of t in [0, 1] (clamped): dark purple (0) through blue and green to yellow (1).
Rgb heat_colour(double t);
inline constexpr Rgb kEmptyCell{0.9, 0.9, 0.9};
struct HeatMapLayout {
  double left_px = 0, top_px = 0, right_px = 0, bottom_px = 0;  // the grid's area
  Range colour{0, 1};
  // The pixel centre of cell (col, row).
  double cell_x_px(int col, const HeatMap& m) const;
  double cell_y_px(int row, const HeatMap& m) const;
};
// Validates (std::invalid_argument: sizes, ranges, values length) and lays out.
HeatMapLayout layout_heat_map(const HeatMap& m);
// Writes <stem>.svg and <stem>.png as write_figure does (atomic per file).
void write_heat_map(const HeatMap& m, const std::string& stem);

// ---- Image strip of a flap cycle ----------------------------------------------------------
//
// Camera: orthographic, from the front-left and above. It sits along the direction
// (cos 20 cos 30, cos 20 sin 30, sin 20) from the scene, i.e. azimuth 30 deg from +x (forward)
// towards +y (left) and elevation 20 deg, and looks back along the opposite direction. World z
// stays vertical on screen. Screen right is (-sin 30, cos 30, 0): as when facing the
// ornithopter, its left (+y) wing is on the right. The flap (wings rotating in the y-z plane)
// is seen nearly face-on (87 % of the span), while the 30 deg azimuth and 20 deg elevation pull
// the front and back wings apart and show sweep and pitch.

// A point seen by the strip camera: right_m and up_m on the screen plane, depth_m along the
// view direction (larger = farther from the camera). All in metres.
struct ViewPoint {
  double right_m = 0, up_m = 0, depth_m = 0;
};
ViewPoint strip_view(const std::array<double, 3>& p_m);
// The unit vector the strip camera looks along (from the camera into the scene), world frame.
std::array<double, 3> strip_view_direction();

struct Polygon3 {
  std::vector<std::array<double, 3>> points;  // world frame, metres, z up; >= 3 for a fill
  int colour = 0;                             // palette_colour index
};
struct Frame {
  std::vector<Polygon3> polygons;
  std::string caption;  // under the frame, e.g. "t = 0.12 s"
};

// Strip layout, pixels. The image is frames x frame_px wide and title_px + frame_px + caption_px
// high (one frame wide for no frames). Frame i draws in the square [i frame_px, (i+1) frame_px) x
// [title_px, title_px + frame_px), its caption in the band below. One scale for all frames: the
// bounding box of every projected point of every frame, centred in each square and fitted
// inside it less pad_px on each side; a scale bar and an x-y-z triad sit in the title band.
struct StripLayout {
  static constexpr int frame_px = 300;
  static constexpr int title_px = 36;
  static constexpr int caption_px = 30;
  static constexpr int pad_px = 12;
  static constexpr int max_frames = 32;  // more: std::invalid_argument
  static constexpr int key_px = 24;      // the key's band under the captions, when there is one
};

// One entry of a strip's key: a palette colour index and what it shows ("front wings").
struct StripKey {
  int colour = 0;
  std::string label;
};

// Writes <stem>.svg and <stem>.png: the frames side by side, each polygon filled
// semi-transparently (alpha 0.5) with an opaque outline, drawn far to near by the mean depth of
// its points (painter's algorithm; equal depths keep their order). A polygon with a non-finite
// point or fewer than 2 points is skipped; a 2-point polygon is a line. Throws like write_figure.
// With a key, the image is key_px higher: a band under the captions names each colour.
void write_strip(const std::vector<Frame>& frames, const std::string& title,
                 const std::string& stem, const std::vector<StripKey>& key = {});

}  // namespace orni::app
