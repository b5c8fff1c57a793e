#include "apps/figures.hpp"

#include <cairo-svg.h>
#include <cairo.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <limits>
#include <memory>
#include <numbers>
#include <stdexcept>

#include "evolve/atomic_file.hpp"

namespace orni::app {

namespace {

// ---- Sizes, pixels ----
constexpr double kTitleFont = 16, kLabelFont = 13, kTickFont = 11, kLegendFont = 11;
constexpr double kTickLen = 5;         // outward from the frame
constexpr double kLineWidth = 1.5;     // Series::Style::line
constexpr double kPointRadius = 2.0;   // Series::Style::points
constexpr int kMinSidePx = 160, kMaxSidePx = 10000;

// ---- cairo helpers ----
struct CairoDeleter {
  void operator()(cairo_t* cr) const { cairo_destroy(cr); }
  void operator()(cairo_surface_t* s) const { cairo_surface_destroy(s); }
};
using CairoPtr = std::unique_ptr<cairo_t, CairoDeleter>;
using SurfacePtr = std::unique_ptr<cairo_surface_t, CairoDeleter>;

// Fixed font options on every context, so text measures the same on the image and SVG surfaces
// (and in layout_figure's scratch context).
void setup_text(cairo_t* cr) {
  cairo_font_options_t* o = cairo_font_options_create();
  cairo_font_options_set_hint_metrics(o, CAIRO_HINT_METRICS_OFF);
  cairo_font_options_set_hint_style(o, CAIRO_HINT_STYLE_NONE);
  cairo_set_font_options(cr, o);
  cairo_font_options_destroy(o);
}

void set_font(cairo_t* cr, double size, bool bold = false, bool italic = false) {
  cairo_select_font_face(cr, "sans", italic ? CAIRO_FONT_SLANT_ITALIC : CAIRO_FONT_SLANT_NORMAL,
                         bold ? CAIRO_FONT_WEIGHT_BOLD : CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr, size);
}

double text_width(cairo_t* cr, const std::string& s) {
  cairo_text_extents_t e;
  cairo_text_extents(cr, s.c_str(), &e);
  return e.x_advance;
}

enum class Align { left, centre, right };

// Text with its baseline at y; x is its left end, centre or right end.
void show_text(cairo_t* cr, const std::string& s, double x, double y, Align a) {
  if (s.empty()) return;
  const double w = text_width(cr, s);
  const double x0 = a == Align::left ? x : a == Align::centre ? x - 0.5 * w : x - w;
  cairo_move_to(cr, x0, y);
  cairo_show_text(cr, s.c_str());
  cairo_new_path(cr);
}

void set_colour(cairo_t* cr, const Rgb& c, double alpha = 1.0) {
  cairo_set_source_rgba(cr, c.r, c.g, c.b, alpha);
}

// A scratch context for measuring text outside a drawing.
struct Scratch {
  SurfacePtr surface{cairo_image_surface_create(CAIRO_FORMAT_ARGB32, 1, 1)};
  CairoPtr cr{cairo_create(surface.get())};
  Scratch() { setup_text(cr.get()); }
};

// ---- Atomic two-file writer ----

[[noreturn]] void fail_write(const std::string& path, const std::string& why) {
  throw std::runtime_error("cannot write figure file '" + path + "': " + why);
}

// A temporary file this write created beside the figure (a new hidden file with an unguessable
// name, created O_EXCL | O_NOFOLLOW by evolve::create_unique_file, so that nothing planted at a
// predictable name is ever followed): removed unless handed over by a successful rename. Only a
// file we created is removed.
struct TmpFile {
  std::string path;
  bool created = false;
  TmpFile() = default;
  TmpFile(const TmpFile&) = delete;
  TmpFile& operator=(const TmpFile&) = delete;
  ~TmpFile() {
    if (created) std::remove(path.c_str());
  }
};

struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};

struct StreamSink {
  std::FILE* f = nullptr;
  int err = 0;  // errno of the first failed write, 0 if none
};

cairo_status_t write_to_sink(void* closure, const unsigned char* data, unsigned int length) {
  auto* sink = static_cast<StreamSink*>(closure);
  if (sink->err != 0) return CAIRO_STATUS_WRITE_ERROR;
  if (std::fwrite(data, 1, length, sink->f) != length) {
    sink->err = errno != 0 ? errno : EIO;
    return CAIRO_STATUS_WRITE_ERROR;
  }
  return CAIRO_STATUS_SUCCESS;
}

using DrawFn = std::function<void(cairo_t*)>;

std::unique_ptr<std::FILE, FileCloser> open_tmp(TmpFile& tmp, const std::string& final_path) {
  const std::filesystem::path target(final_path);
  const std::string dir = target.has_parent_path() ? target.parent_path().string() : ".";
  int fd = -1;
  try {
    fd = evolve::create_unique_file(dir, "." + target.filename().string() + ".tmp-", tmp.path);
  } catch (const std::exception& e) {
    fail_write(final_path, e.what());
  }
  tmp.created = true;
  errno = 0;
  std::unique_ptr<std::FILE, FileCloser> f(::fdopen(fd, "wb"));
  if (!f) {
    ::close(fd);
    fail_write(final_path, std::strerror(errno != 0 ? errno : EIO));
  }
  return f;
}

void close_tmp(std::unique_ptr<std::FILE, FileCloser>& f, const StreamSink& sink,
               cairo_status_t status, const std::string& final_path) {
  if (sink.err != 0) fail_write(final_path, std::strerror(sink.err));
  if (status != CAIRO_STATUS_SUCCESS) fail_write(final_path, cairo_status_to_string(status));
  errno = 0;
  const int rc = std::fclose(f.release());
  if (rc != 0) fail_write(final_path, std::strerror(errno != 0 ? errno : EIO));
}

void check_drawing(cairo_t* cr, const std::string& final_path) {
  const cairo_status_t st = cairo_status(cr);
  if (st != CAIRO_STATUS_SUCCESS) fail_write(final_path, cairo_status_to_string(st));
}

void render_svg(int w, int h, const DrawFn& draw, TmpFile& tmp, const std::string& final_path) {
  auto f = open_tmp(tmp, final_path);
  StreamSink sink{f.get()};
  cairo_status_t status;
  {
    SurfacePtr s(cairo_svg_surface_create_for_stream(write_to_sink, &sink, w, h));
    cairo_svg_surface_set_document_unit(s.get(), CAIRO_SVG_UNIT_PX);
    {
      CairoPtr cr(cairo_create(s.get()));
      setup_text(cr.get());
      draw(cr.get());
      check_drawing(cr.get(), final_path);
    }
    cairo_surface_finish(s.get());  // writes the document
    status = cairo_surface_status(s.get());
  }
  close_tmp(f, sink, status, final_path);
}

void render_png(int w, int h, const DrawFn& draw, TmpFile& tmp, const std::string& final_path) {
  SurfacePtr s(cairo_image_surface_create(CAIRO_FORMAT_ARGB32, w, h));
  if (cairo_surface_status(s.get()) != CAIRO_STATUS_SUCCESS)
    fail_write(final_path, cairo_status_to_string(cairo_surface_status(s.get())));
  {
    CairoPtr cr(cairo_create(s.get()));
    setup_text(cr.get());
    draw(cr.get());
    check_drawing(cr.get(), final_path);
  }
  cairo_surface_flush(s.get());
  auto f = open_tmp(tmp, final_path);
  StreamSink sink{f.get()};
  const cairo_status_t status = cairo_surface_write_to_png_stream(s.get(), write_to_sink, &sink);
  close_tmp(f, sink, status, final_path);
}

// Renders both files to .tmp, then renames both into place.
void write_svg_and_png(int w, int h, const DrawFn& draw, const std::string& stem) {
  const std::string svg = stem + ".svg", png = stem + ".png";
  TmpFile svg_tmp, png_tmp;
  render_svg(w, h, draw, svg_tmp, svg);
  render_png(w, h, draw, png_tmp, png);
  for (auto* p : {&svg_tmp, &png_tmp}) {
    const std::string& final_path = p == &svg_tmp ? svg : png;
    std::error_code ec;
    std::filesystem::rename(p->path, final_path, ec);
    if (ec) fail_write(final_path, ec.message());
    p->created = false;
  }
}

// ---- Numbers ----

bool finite(double v) { return std::isfinite(v); }

// n x 10^e, as exact as a double allows: exact for |n| < 2^53 and 0 <= e <= 22, correctly
// rounded for -22 <= e < 0.
double scaled(double n, int e) {
  if (e >= 0 && e <= 22) return n * std::pow(10.0, e);
  if (e < 0 && e >= -22) return n / std::pow(10.0, -e);
  return n * std::pow(10.0, e);
}

Range auto_range(double mn, double mx, bool any) {
  if (!any) return {0.0, 1.0};
  const double lowest = std::numeric_limits<double>::lowest();
  const double highest = std::numeric_limits<double>::max();
  if (mn == mx) {
    const double h = mn == 0 ? 0.5 : 0.05 * std::abs(mn);
    return {std::max(lowest, mn - h), std::min(highest, mn + h)};
  }
  const double m = 0.04 * mx - 0.04 * mn;  // 4 % of the span, without overflowing
  return {std::max(lowest, mn - m), std::min(highest, mx + m)};
}

// The labels of one axis share one format: fixed, with as many decimals as the step needs, or,
// for very large or small values, %g with enough significant digits to tell ticks apart.
std::vector<std::string> tick_labels(const Ticks& t) {
  std::vector<std::string> out;
  if (t.values.empty()) return out;
  const int e = static_cast<int>(std::floor(std::log10(t.step) + 1e-9));
  double max_abs = 0;
  for (double v : t.values) max_abs = std::max(max_abs, std::abs(v));
  const bool fixed = max_abs < 1e7 && t.step >= 1e-4;
  out.reserve(t.values.size());
  for (double v : t.values) {
    char buf[64];
    if (fixed) {
      std::snprintf(buf, sizeof buf, "%.*f", std::max(0, -e), v == 0 ? 0.0 : v);  // no "-0"
    } else {
      const int mag = v == 0 ? e : static_cast<int>(std::floor(std::log10(std::abs(v))));
      std::snprintf(buf, sizeof buf, "%.*g", std::clamp(mag - e + 1, 1, 15), v == 0 ? 0.0 : v);
    }
    out.emplace_back(buf);
  }
  return out;
}

double max_width(cairo_t* cr, const std::vector<std::string>& labels) {
  double w = 0;
  for (const auto& s : labels) w = std::max(w, text_width(cr, s));
  return w;
}

constexpr double kLegendRow = 16, kLegendSample = 22;

// The legend's box for the figure's labelled series, px: {0, 0} with fewer than two.
std::pair<double, double> legend_size(cairo_t* cr, const Figure& fig) {
  int n = 0;
  double label_w = 0;
  set_font(cr, kLegendFont);
  for (const Series& s : fig.series) {
    if (s.label.empty()) continue;
    ++n;
    label_w = std::max(label_w, text_width(cr, s.label));
  }
  if (n < 2) return {0, 0};
  set_font(cr, kTickFont);
  return {std::ceil(8 + kLegendSample + 6 + label_w + 8), 6 + kLegendRow * n + 2};
}

void check_range(const std::optional<Range>& r, const char* axis) {
  if (!r) return;
  if (!(finite(r->first) && finite(r->second) && r->first < r->second))
    throw std::invalid_argument(std::string("figure: the fixed ") + axis +
                                " range must be finite with first < second");
}

// Liang-Barsky: clips the segment a + t (b - a), t in [0, 1], to the box; false if it misses.
// In long double so that no difference of finite doubles overflows.
using LPoint = std::array<long double, 2>;
bool clip_segment(const LPoint& a, const LPoint& b, const LPoint& lo, const LPoint& hi,
                  long double& t0, long double& t1) {
  t0 = 0;
  t1 = 1;
  for (int k = 0; k < 2; ++k) {
    const long double d = b[k] - a[k];
    const long double p[2] = {-d, d};
    const long double q[2] = {a[k] - lo[k], hi[k] - a[k]};
    for (int j = 0; j < 2; ++j) {
      if (p[j] == 0) {
        if (q[j] < 0) return false;
      } else {
        const long double r = q[j] / p[j];
        if (p[j] < 0) {
          if (r > t1) return false;
          t0 = std::max(t0, r);
        } else {
          if (r < t0) return false;
          t1 = std::min(t1, r);
        }
      }
    }
  }
  return t0 <= t1;
}

// ---- Plot drawing ----

// An error bar's half-height at point k: 0 when it has none.
double error_bar(const Series& s, std::size_t k) {
  if (s.y_err.empty()) return 0;
  const double e = s.y_err[k];
  return finite(e) && e > 0 ? e : 0;
}

void draw_error_bars(cairo_t* cr, const Series& s, const PlotLayout& L) {
  if (s.y_err.empty()) return;
  cairo_set_line_width(cr, 1);
  for (std::size_t k = 0; k < s.x.size(); ++k) {
    const double e = error_bar(s, k);
    if (!finite(s.x[k]) || !finite(s.y[k]) || e <= 0) continue;
    const double x = L.to_px_x(s.x[k]), lo = L.to_px_y(s.y[k] - e), hi = L.to_px_y(s.y[k] + e);
    cairo_move_to(cr, x, lo);
    cairo_line_to(cr, x, hi);
    for (const double y : {lo, hi}) {
      cairo_move_to(cr, x - 3, y);
      cairo_line_to(cr, x + 3, y);
    }
  }
  cairo_stroke(cr);
}

void draw_series(cairo_t* cr, const Series& s, const Rgb& colour, const PlotLayout& L) {
  const std::size_t n = s.x.size();
  auto ok = [&](std::size_t i) { return finite(s.x[i]) && finite(s.y[i]); };
  // The data box, grown by 2 % so that clipped ends fall outside the plot area's cairo clip.
  const long double gx = 0.02L * (static_cast<long double>(L.x.second) - L.x.first);
  const long double gy = 0.02L * (static_cast<long double>(L.y.second) - L.y.first);
  const LPoint lo{L.x.first - gx, L.y.first - gy}, hi{L.x.second + gx, L.y.second + gy};
  auto in_box = [&](std::size_t i) {
    return s.x[i] >= lo[0] && s.x[i] <= hi[0] && s.y[i] >= lo[1] && s.y[i] <= hi[1];
  };
  auto px = [&](long double x, long double y) {
    return std::array<double, 2>{L.to_px_x(static_cast<double>(x)),
                                 L.to_px_y(static_cast<double>(y))};
  };
  set_colour(cr, colour);
  draw_error_bars(cr, s, L);
  if (s.style == Series::Style::points) {
    for (std::size_t i = 0; i < n; ++i) {
      if (!ok(i) || !in_box(i)) continue;
      const auto p = px(s.x[i], s.y[i]);
      cairo_new_sub_path(cr);
      cairo_arc(cr, p[0], p[1], kPointRadius, 0, 2 * std::numbers::pi);
    }
    cairo_fill(cr);
    return;
  }
  cairo_set_line_width(cr, kLineWidth);
  cairo_set_line_join(cr, CAIRO_LINE_JOIN_ROUND);
  cairo_set_line_cap(cr, CAIRO_LINE_CAP_ROUND);
  bool pen = false;  // the path's current point is the unclipped end of the last segment
  for (std::size_t i = 0; i + 1 < n; ++i) {
    if (!ok(i) || !ok(i + 1)) {
      pen = false;
      continue;
    }
    const LPoint a{s.x[i], s.y[i]}, b{s.x[i + 1], s.y[i + 1]};
    long double t0, t1;
    if (!clip_segment(a, b, lo, hi, t0, t1)) {
      pen = false;
      continue;
    }
    const auto p = px(a[0] + t0 * (b[0] - a[0]), a[1] + t0 * (b[1] - a[1]));
    const auto q = px(a[0] + t1 * (b[0] - a[0]), a[1] + t1 * (b[1] - a[1]));
    if (!pen || t0 > 0) cairo_move_to(cr, p[0], p[1]);
    cairo_line_to(cr, q[0], q[1]);
    pen = t1 >= 1;
  }
  cairo_stroke(cr);
  // A finite point with no finite neighbour would draw nothing: make it a dot.
  for (std::size_t i = 0; i < n; ++i) {
    if (!ok(i) || !in_box(i)) continue;
    if ((i > 0 && ok(i - 1)) || (i + 1 < n && ok(i + 1))) continue;
    const auto p = px(s.x[i], s.y[i]);
    cairo_new_sub_path(cr);
    cairo_arc(cr, p[0], p[1], kLineWidth, 0, 2 * std::numbers::pi);
  }
  cairo_fill(cr);
}

Rgb series_colour(const Figure& fig, std::size_t i) {
  return fig.series[i].colour.value_or(palette_colour(static_cast<int>(i % 1024)));
}

void draw_legend(cairo_t* cr, const Figure& fig, const PlotLayout& L) {
  if (L.legend_w_px <= 0) return;
  set_font(cr, kLegendFont);
  const double x0 = L.legend_x_px, y0 = L.legend_y_px;
  cairo_rectangle(cr, x0 + 0.5, y0 + 0.5, L.legend_w_px, L.legend_h_px);
  cairo_set_source_rgb(cr, 0.6, 0.6, 0.6);
  cairo_set_line_width(cr, 1);
  cairo_stroke(cr);
  std::size_t k = 0;
  for (std::size_t i = 0; i < fig.series.size(); ++i) {
    const Series& s = fig.series[i];
    if (s.label.empty()) continue;
    const double base = y0 + 6 + kLegendRow * static_cast<double>(k++) + 11;
    const double mid = base - 4;
    set_colour(cr, series_colour(fig, i));
    if (s.style == Series::Style::points) {
      cairo_arc(cr, x0 + 8 + 0.5 * kLegendSample, mid, 3, 0, 2 * std::numbers::pi);
      cairo_fill(cr);
    } else {
      cairo_set_line_width(cr, kLineWidth);
      cairo_move_to(cr, x0 + 8, mid);
      cairo_line_to(cr, x0 + 8 + kLegendSample, mid);
      cairo_stroke(cr);
    }
    cairo_set_source_rgb(cr, 0, 0, 0);
    show_text(cr, s.label, x0 + 8 + kLegendSample + 6, base, Align::left);
  }
}

void draw_figure(cairo_t* cr, const Figure& fig, const PlotLayout& L) {
  const double W = fig.width_px, H = fig.height_px;
  cairo_set_source_rgb(cr, 1, 1, 1);
  cairo_paint(cr);

  // Data, clipped to the plot area.
  cairo_save(cr);
  cairo_rectangle(cr, L.left_px, L.top_px, L.right_px - L.left_px, L.bottom_px - L.top_px);
  cairo_clip(cr);
  for (std::size_t i = 0; i < fig.series.size(); ++i)
    draw_series(cr, fig.series[i], series_colour(fig, i), L);
  cairo_restore(cr);

  // Frame, just outside the plot area, and ticks.
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_set_line_width(cr, 1);
  cairo_rectangle(cr, L.left_px - 0.5, L.top_px - 0.5, L.right_px - L.left_px + 1,
                  L.bottom_px - L.top_px + 1);
  cairo_stroke(cr);
  set_font(cr, kTickFont);
  const auto xl = tick_labels(L.x_ticks), yl = tick_labels(L.y_ticks);
  for (std::size_t k = 0; k < xl.size(); ++k) {
    const double px = std::floor(L.to_px_x(L.x_ticks.values[k])) + 0.5;
    cairo_move_to(cr, px, L.bottom_px + 1);
    cairo_line_to(cr, px, L.bottom_px + 1 + kTickLen);
    cairo_stroke(cr);
    show_text(cr, xl[k], px, L.bottom_px + 1 + kTickLen + 3 + kTickFont, Align::centre);
  }
  for (std::size_t k = 0; k < yl.size(); ++k) {
    const double py = std::floor(L.to_px_y(L.y_ticks.values[k])) + 0.5;
    cairo_move_to(cr, L.left_px - 1, py);
    cairo_line_to(cr, L.left_px - 1 - kTickLen, py);
    cairo_stroke(cr);
    show_text(cr, yl[k], L.left_px - 1 - kTickLen - 3, py + 4, Align::right);
  }

  // Title and axis labels.
  set_font(cr, kTitleFont, true);
  show_text(cr, fig.title, 0.5 * W, 26, Align::centre);
  set_font(cr, kLabelFont);
  show_text(cr, fig.x_label, 0.5 * (L.left_px + L.right_px), H - 12, Align::centre);
  if (!fig.y_label.empty()) {
    cairo_save(cr);
    cairo_translate(cr, 10 + kLabelFont - 2, 0.5 * (L.top_px + L.bottom_px));
    cairo_rotate(cr, -0.5 * std::numbers::pi);
    show_text(cr, fig.y_label, 0, 0, Align::centre);
    cairo_restore(cr);
  }

  if (!L.has_data) {
    set_font(cr, kLabelFont, false, true);
    cairo_set_source_rgb(cr, 0.45, 0.45, 0.45);
    show_text(cr, "no data", 0.5 * (L.left_px + L.right_px), 0.5 * (L.top_px + L.bottom_px) + 4,
              Align::centre);
  }
  draw_legend(cr, fig, L);
}

// ---- Strip ----

constexpr double kAzimuthRad = 30.0 * std::numbers::pi / 180.0;
constexpr double kElevationRad = 20.0 * std::numbers::pi / 180.0;

struct Projected {
  std::vector<std::array<double, 2>> pts;  // right_m, up_m
  double depth_m = 0;                      // mean
  int colour = 0;
};

// A nice length (1, 2 or 5 x 10^k) at most `max_m`.
double nice_floor(double max_m) {
  const int e = static_cast<int>(std::floor(std::log10(max_m)));
  for (int m : {5, 2, 1})
    if (scaled(m, e) <= max_m * (1 + 1e-12)) return scaled(m, e);
  return scaled(5, e - 1);
}

std::string length_label(double m) {
  char buf[64];
  if (m >= 1)
    std::snprintf(buf, sizeof buf, "%g m", m);
  else if (m >= 0.01)
    std::snprintf(buf, sizeof buf, "%g cm", m * 100);
  else
    std::snprintf(buf, sizeof buf, "%g mm", m * 1000);
  return buf;
}

}  // namespace

// ---- Public ----

Rgb palette_colour(int index) {
  static constexpr Rgb kPalette[] = {
      {0.000, 0.447, 0.698},  // blue #0072B2
      {0.835, 0.369, 0.000},  // vermillion #D55E00
      {0.000, 0.620, 0.451},  // bluish green #009E73
      {0.800, 0.475, 0.655},  // reddish purple #CC79A7
      {0.902, 0.624, 0.000},  // orange #E69F00
      {0.337, 0.706, 0.914},  // sky blue #56B4E9
      {0.000, 0.000, 0.000},  // black
      {0.941, 0.894, 0.259},  // yellow #F0E442
  };
  constexpr int n = static_cast<int>(std::size(kPalette));
  return kPalette[((index % n) + n) % n];
}

Ticks nice_ticks(double lo, double hi, int target, double min_step) {
  Ticks t;
  if (!(finite(lo) && finite(hi) && lo < hi && target >= 1)) return t;
  // The span / target, without overflow; never below min_step.
  const double raw = std::max(hi / target - lo / target, min_step);
  if (!(raw > 0) || !finite(raw)) return t;
  int e = static_cast<int>(std::floor(std::log10(raw)));
  int m = 10;
  for (int c : {1, 2, 5}) {
    if (scaled(c, e) >= raw * (1 - 1e-12)) {
      m = c;
      break;
    }
  }
  if (m == 10) {
    m = 1;
    ++e;
  }
  const double step = scaled(m, e);
  const double kmin = std::ceil(lo / step - 1e-9), kmax = std::floor(hi / step + 1e-9);
  // Beyond this the integers k m are no longer exact (a span near the precision of lo, hi).
  if (!(std::abs(kmin) < 1e15 && std::abs(kmax) < 1e15)) return t;
  t.step = step;
  for (auto k = static_cast<long long>(kmin); k <= static_cast<long long>(kmax); ++k) {
    const double v = scaled(static_cast<double>(k * m), e);
    t.values.push_back(v == 0 ? 0.0 : v);
  }
  return t;
}

double PlotLayout::to_px_x(double v) const {
  const long double f = (static_cast<long double>(v) - x.first) / (static_cast<long double>(x.second) - x.first);
  return static_cast<double>(left_px + f * (right_px - left_px));
}

double PlotLayout::to_px_y(double v) const {
  const long double f = (static_cast<long double>(v) - y.first) / (static_cast<long double>(y.second) - y.first);
  return static_cast<double>(bottom_px - f * (bottom_px - top_px));
}

PlotLayout layout_figure(const Figure& fig) {
  if (fig.width_px < kMinSidePx || fig.width_px > kMaxSidePx || fig.height_px < kMinSidePx ||
      fig.height_px > kMaxSidePx)
    throw std::invalid_argument("figure: width_px and height_px must be in [" +
                                std::to_string(kMinSidePx) + ", " + std::to_string(kMaxSidePx) +
                                "], got " + std::to_string(fig.width_px) + " x " +
                                std::to_string(fig.height_px));
  check_range(fig.x_range, "x");
  check_range(fig.y_range, "y");
  double xmin = 0, xmax = 0, ymin = 0, ymax = 0;
  bool any = false;
  for (std::size_t i = 0; i < fig.series.size(); ++i) {
    const Series& s = fig.series[i];
    if (s.x.size() != s.y.size())
      throw std::invalid_argument("figure: series " + std::to_string(i) + " (\"" + s.label +
                                  "\") has " + std::to_string(s.x.size()) + " x but " +
                                  std::to_string(s.y.size()) + " y values");
    if (!s.y_err.empty() && s.y_err.size() != s.x.size())
      throw std::invalid_argument("figure: series " + std::to_string(i) + " (\"" + s.label +
                                  "\") has " + std::to_string(s.x.size()) + " points but " +
                                  std::to_string(s.y_err.size()) + " error bars");
    for (std::size_t k = 0; k < s.x.size(); ++k) {
      if (!finite(s.x[k]) || !finite(s.y[k])) continue;
      const double e = error_bar(s, k);
      if (!any) {
        xmin = xmax = s.x[k];
        ymin = ymax = s.y[k];
        any = true;
      }
      xmin = std::min(xmin, s.x[k]);
      xmax = std::max(xmax, s.x[k]);
      ymin = std::min(ymin, s.y[k] - e);
      ymax = std::max(ymax, s.y[k] + e);
    }
  }
  PlotLayout L;
  L.has_data = any;
  L.x = fig.x_range ? *fig.x_range : auto_range(xmin, xmax, any);
  L.y = fig.y_range ? *fig.y_range : auto_range(ymin, ymax, any);

  Scratch scratch;
  cairo_t* cr = scratch.cr.get();
  set_font(cr, kTickFont);
  const double W = fig.width_px, H = fig.height_px;
  L.top_px = fig.title.empty() ? 16 : 40;
  L.bottom_px = H - (fig.x_label.empty() ? 30 : 53);
  const double plot_h = L.bottom_px - L.top_px;
  L.y_ticks = nice_ticks(L.y.first, L.y.second, std::max(2, static_cast<int>(plot_h / 45)));
  const double y_label_w = max_width(cr, tick_labels(L.y_ticks));
  L.left_px = std::ceil(10 + (fig.y_label.empty() ? 0 : kLabelFont + 8) + y_label_w + 3 +
                        kTickLen + 1);
  L.right_px = W - 20;
  // The legend's column, right of the plot: the plot ends where it begins.
  const auto [legend_w, legend_h] = legend_size(cr, fig);
  if (legend_w > 0) {
    L.legend_w_px = legend_w;
    L.legend_h_px = legend_h;
    L.legend_x_px = std::floor(W - 10 - legend_w);
    L.legend_y_px = L.top_px;
    L.right_px = L.legend_x_px - 12;
  }
  // x ticks: as many as fit with 12 px between labels.
  for (int target = std::max(2, static_cast<int>((L.right_px - L.left_px) / 70)); target >= 2;
       --target) {
    L.x_ticks = nice_ticks(L.x.first, L.x.second, target, fig.x_whole ? 1.0 : 0.0);
    const auto labels = tick_labels(L.x_ticks);
    double total = 0;
    for (const auto& s : labels) total += text_width(cr, s) + 12;
    if (total <= L.right_px - L.left_px) break;
  }
  // Room for the last x tick label's right half.
  if (!L.x_ticks.values.empty()) {
    const double w = text_width(cr, tick_labels(L.x_ticks).back());
    // The last tick sits at fraction f of the plot width; shrink the plot until its label ends
    // 4 px inside the image (the ticks stay valid: they only move left).
    const double f = (L.to_px_x(L.x_ticks.values.back()) - L.left_px) / (L.right_px - L.left_px);
    const double edge = legend_w > 0 ? L.right_px + 8 : W - 1 - 4;  // the legend's column too
    const double room = edge - 0.5 * w - L.left_px;  // for f x (right_px - left_px)
    if (f > 0 && f * (L.right_px - L.left_px) > room)
      L.right_px = std::floor(L.left_px + room / f);
  }
  if (L.right_px - L.left_px < 40 || L.bottom_px - L.top_px < 40)
    throw std::invalid_argument("figure: " + std::to_string(fig.width_px) + " x " +
                                std::to_string(fig.height_px) +
                                " px leaves no room for the plot inside its labels");
  return L;
}

void write_figure(const Figure& fig, const std::string& stem) {
  const PlotLayout L = layout_figure(fig);
  write_svg_and_png(
      fig.width_px, fig.height_px, [&](cairo_t* cr) { draw_figure(cr, fig, L); }, stem);
}

// ---- Heat map ----

Rgb heat_colour(double t) {
  // Five stops of matplotlib's viridis, linearly between.
  static constexpr Rgb kStops[] = {{0.267, 0.005, 0.329}, {0.229, 0.322, 0.546},
                                   {0.128, 0.567, 0.551}, {0.369, 0.789, 0.383},
                                   {0.993, 0.906, 0.144}};
  t = std::isfinite(t) ? std::clamp(t, 0.0, 1.0) : 0.0;
  const double at = t * 4.0;
  const int i = std::min(3, static_cast<int>(at));
  const double f = at - i;
  const Rgb& a = kStops[i];
  const Rgb& b = kStops[i + 1];
  return {a.r + f * (b.r - a.r), a.g + f * (b.g - a.g), a.b + f * (b.b - a.b)};
}

double HeatMapLayout::cell_x_px(int col, const HeatMap& m) const {
  return left_px + (col + 0.5) * (right_px - left_px) / m.cols;
}
double HeatMapLayout::cell_y_px(int row, const HeatMap& m) const {
  return bottom_px - (row + 0.5) * (bottom_px - top_px) / m.rows;
}

HeatMapLayout layout_heat_map(const HeatMap& m) {
  if (m.width_px < 240 || m.width_px > 10000 || m.height_px < 240 || m.height_px > 10000)
    throw std::invalid_argument("heat map: size must be 240..10000 px each way");
  if (m.cols < 1 || m.rows < 1 || m.cols > 1000 || m.rows > 1000)
    throw std::invalid_argument("heat map: 1..1000 columns and rows");
  if (m.values.size() != static_cast<std::size_t>(m.cols) * static_cast<std::size_t>(m.rows))
    throw std::invalid_argument("heat map: " + std::to_string(m.values.size()) + " values for " +
                                std::to_string(m.cols) + " x " + std::to_string(m.rows) + " cells");
  check_range(m.x, "x");
  check_range(m.y, "y");
  HeatMapLayout L;
  L.left_px = 70;
  L.top_px = 40;
  L.right_px = m.width_px - 120;
  L.bottom_px = m.height_px - 55;
  if (m.colour_range) {
    check_range(*m.colour_range, "colour");
    L.colour = *m.colour_range;
  } else {
    bool any = false;
    for (const double v : m.values) {
      if (!finite(v)) continue;
      L.colour = any ? Range{std::min(L.colour.first, v), std::max(L.colour.second, v)} : Range{v, v};
      any = true;
    }
    if (!any) L.colour = {0, 1};
    if (!(L.colour.first < L.colour.second)) L.colour = {L.colour.first - 0.5, L.colour.first + 0.5};
  }
  return L;
}

namespace {

double heat_t(const HeatMapLayout& L, double v) {
  return (v - L.colour.first) / (L.colour.second - L.colour.first);
}

void draw_heat_axes(cairo_t* cr, const HeatMap& m, const HeatMapLayout& L) {
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_set_line_width(cr, 1);
  cairo_rectangle(cr, L.left_px - 0.5, L.top_px - 0.5, L.right_px - L.left_px + 1,
                  L.bottom_px - L.top_px + 1);
  cairo_stroke(cr);
  set_font(cr, kTickFont);
  const Ticks xt = nice_ticks(m.x.first, m.x.second, 6), yt = nice_ticks(m.y.first, m.y.second, 6);
  const auto xl = tick_labels(xt), yl = tick_labels(yt);
  for (std::size_t k = 0; k < xl.size(); ++k) {
    const double px = std::floor(L.left_px + (xt.values[k] - m.x.first) / (m.x.second - m.x.first) *
                                                 (L.right_px - L.left_px)) + 0.5;
    cairo_move_to(cr, px, L.bottom_px + 1);
    cairo_line_to(cr, px, L.bottom_px + 1 + kTickLen);
    cairo_stroke(cr);
    show_text(cr, xl[k], px, L.bottom_px + 1 + kTickLen + 3 + kTickFont, Align::centre);
  }
  for (std::size_t k = 0; k < yl.size(); ++k) {
    const double py = std::floor(L.bottom_px - (yt.values[k] - m.y.first) / (m.y.second - m.y.first) *
                                                   (L.bottom_px - L.top_px)) + 0.5;
    cairo_move_to(cr, L.left_px - 1, py);
    cairo_line_to(cr, L.left_px - 1 - kTickLen, py);
    cairo_stroke(cr);
    show_text(cr, yl[k], L.left_px - 1 - kTickLen - 3, py + 4, Align::right);
  }
  set_font(cr, kTitleFont, true);
  show_text(cr, m.title, 0.5 * m.width_px, 26, Align::centre);
  set_font(cr, kLabelFont);
  show_text(cr, m.x_label, 0.5 * (L.left_px + L.right_px), m.height_px - 12, Align::centre);
  cairo_save(cr);
  cairo_translate(cr, 10 + kLabelFont - 2, 0.5 * (L.top_px + L.bottom_px));
  cairo_rotate(cr, -0.5 * std::numbers::pi);
  show_text(cr, m.y_label, 0, 0, Align::centre);
  cairo_restore(cr);
}

// The colour bar right of the grid: the scale bottom (low) to top (high), ticks and label.
void draw_colour_bar(cairo_t* cr, const HeatMap& m, const HeatMapLayout& L) {
  const double x0 = L.right_px + 20, w = 18, top = L.top_px, bottom = L.bottom_px;
  for (int py = static_cast<int>(top); py < static_cast<int>(bottom); ++py) {
    set_colour(cr, heat_colour((bottom - py - 0.5) / (bottom - top)));
    cairo_rectangle(cr, x0, py, w, 1);
    cairo_fill(cr);
  }
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_rectangle(cr, x0 - 0.5, top - 0.5, w + 1, bottom - top + 1);
  cairo_stroke(cr);
  set_font(cr, kTickFont);
  const Ticks t = nice_ticks(L.colour.first, L.colour.second, 5);
  const auto labels = tick_labels(t);
  for (std::size_t k = 0; k < labels.size(); ++k) {
    const double py = std::floor(bottom - heat_t(L, t.values[k]) * (bottom - top)) + 0.5;
    cairo_move_to(cr, x0 + w, py);
    cairo_line_to(cr, x0 + w + 4, py);
    cairo_stroke(cr);
    show_text(cr, labels[k], x0 + w + 6, py + 4, Align::left);
  }
  set_font(cr, kLabelFont);
  cairo_save(cr);
  cairo_translate(cr, m.width_px - 10, 0.5 * (top + bottom));
  cairo_rotate(cr, -0.5 * std::numbers::pi);
  show_text(cr, m.colour_label, 0, 0, Align::centre);
  cairo_restore(cr);
}

void draw_heat_map(cairo_t* cr, const HeatMap& m, const HeatMapLayout& L) {
  cairo_set_source_rgb(cr, 1, 1, 1);
  cairo_paint(cr);
  const double cw = (L.right_px - L.left_px) / m.cols, ch = (L.bottom_px - L.top_px) / m.rows;
  for (int r = 0; r < m.rows; ++r) {
    for (int c = 0; c < m.cols; ++c) {
      const double v = m.values[static_cast<std::size_t>(r) * static_cast<std::size_t>(m.cols) +
                                static_cast<std::size_t>(c)];
      set_colour(cr, finite(v) ? heat_colour(heat_t(L, v)) : kEmptyCell);
      cairo_rectangle(cr, L.left_px + c * cw, L.bottom_px - (r + 1) * ch, cw, ch);
      cairo_fill(cr);
    }
  }
  draw_heat_axes(cr, m, L);
  draw_colour_bar(cr, m, L);
}

}  // namespace

void write_heat_map(const HeatMap& m, const std::string& stem) {
  const HeatMapLayout L = layout_heat_map(m);
  write_svg_and_png(m.width_px, m.height_px, [&](cairo_t* cr) { draw_heat_map(cr, m, L); }, stem);
}

std::array<double, 3> strip_view_direction() {
  return {-std::cos(kElevationRad) * std::cos(kAzimuthRad),
          -std::cos(kElevationRad) * std::sin(kAzimuthRad), -std::sin(kElevationRad)};
}

ViewPoint strip_view(const std::array<double, 3>& p) {
  const double ca = std::cos(kAzimuthRad), sa = std::sin(kAzimuthRad);
  const double ce = std::cos(kElevationRad), se = std::sin(kElevationRad);
  const auto f = strip_view_direction();
  ViewPoint v;
  v.right_m = -sa * p[0] + ca * p[1];
  v.up_m = -se * ca * p[0] - se * sa * p[1] + ce * p[2];
  v.depth_m = f[0] * p[0] + f[1] * p[1] + f[2] * p[2];
  return v;
}

namespace {

// The key's band at y0: a swatch (filled as the polygons are) and the label, for each entry.
void draw_strip_key(cairo_t* cr, const std::vector<StripKey>& key, double y0) {
  double x = 10;
  set_font(cr, 12);
  for (const StripKey& k : key) {
    const Rgb c = palette_colour(k.colour);
    cairo_rectangle(cr, x + 0.5, y0 + 5.5, 14, 12);
    set_colour(cr, c, 0.5);
    cairo_fill_preserve(cr);
    set_colour(cr, c);
    cairo_set_line_width(cr, 1.2);
    cairo_stroke(cr);
    cairo_set_source_rgb(cr, 0, 0, 0);
    show_text(cr, k.label, x + 20, y0 + 16, Align::left);
    x += 20 + text_width(cr, k.label) + 18;
  }
}

}  // namespace

void write_strip(const std::vector<Frame>& frames, const std::string& title,
                 const std::string& stem, const std::vector<StripKey>& key) {
  using SL = StripLayout;
  if (frames.size() > static_cast<std::size_t>(SL::max_frames))
    throw std::invalid_argument("strip: " + std::to_string(frames.size()) +
                                " frames, at most " + std::to_string(SL::max_frames));
  const int n = std::max(1, static_cast<int>(frames.size()));
  const int W = n * SL::frame_px;
  const int H = SL::title_px + SL::frame_px + SL::caption_px + (key.empty() ? 0 : SL::key_px);

  // Project, skip bad polygons, sort far to near, and find the common bounding box.
  std::vector<std::vector<Projected>> proj(frames.size());
  double rmin = 0, rmax = 0, umin = 0, umax = 0;
  bool any = false;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    for (const Polygon3& poly : frames[i].polygons) {
      if (poly.points.size() < 2) continue;
      Projected pr;
      pr.colour = poly.colour;
      bool good = true;
      for (const auto& p : poly.points) {
        const ViewPoint v = strip_view(p);
        if (!finite(v.right_m) || !finite(v.up_m) || !finite(v.depth_m)) {
          good = false;
          break;
        }
        pr.pts.push_back({v.right_m, v.up_m});
        pr.depth_m += v.depth_m / static_cast<double>(poly.points.size());
      }
      if (!good) continue;
      for (const auto& q : pr.pts) {
        if (!any) {
          rmin = rmax = q[0];
          umin = umax = q[1];
          any = true;
        }
        rmin = std::min(rmin, q[0]);
        rmax = std::max(rmax, q[0]);
        umin = std::min(umin, q[1]);
        umax = std::max(umax, q[1]);
      }
      proj[i].push_back(std::move(pr));
    }
    std::stable_sort(proj[i].begin(), proj[i].end(),
                     [](const Projected& a, const Projected& b) { return a.depth_m > b.depth_m; });
  }
  const double avail = SL::frame_px - 2 * SL::pad_px;
  const double bw = rmax - rmin, bh = umax - umin;
  double scale = 1;  // px per metre
  if (bw > 0 && bh > 0)
    scale = std::min(avail / bw, avail / bh);
  else if (bw > 0)
    scale = avail / bw;
  else if (bh > 0)
    scale = avail / bh;
  if (!finite(scale) || !(scale > 0)) scale = 1;
  const double rc = 0.5 * rmin + 0.5 * rmax, uc = 0.5 * umin + 0.5 * umax;

  auto draw = [&](cairo_t* cr) {
    cairo_set_source_rgb(cr, 1, 1, 1);
    cairo_paint(cr);
    set_font(cr, 15, true);
    cairo_set_source_rgb(cr, 0, 0, 0);
    show_text(cr, title, 10, 24, Align::left);

    // Scale bar and axis triad, right-aligned in the title band.
    double x_right = W - 10;
    cairo_set_line_width(cr, 1.2);
    if (any && bw + bh > 0) {
      const double len_m = nice_floor(0.25 * avail / scale);
      const double len_px = len_m * scale;
      cairo_move_to(cr, x_right - len_px, 18);
      cairo_line_to(cr, x_right, 18);
      cairo_move_to(cr, x_right - len_px, 14);
      cairo_line_to(cr, x_right - len_px, 22);
      cairo_move_to(cr, x_right, 14);
      cairo_line_to(cr, x_right, 22);
      cairo_stroke(cr);
      set_font(cr, 11);
      const std::string label = length_label(len_m);
      show_text(cr, label, x_right - len_px - 6, 22, Align::right);
      x_right -= len_px + 6 + text_width(cr, label) + 24;
    }
    set_font(cr, 9);
    const char* names[3] = {"x", "y", "z"};
    const double ox = x_right - 14, oy = 22;
    for (int k = 0; k < 3; ++k) {
      std::array<double, 3> u{0, 0, 0};
      u[static_cast<std::size_t>(k)] = 1;
      const ViewPoint v = strip_view(u);
      const double tx = ox + 12 * v.right_m, ty = oy - 12 * v.up_m;
      cairo_set_source_rgb(cr, 0.3, 0.3, 0.3);
      cairo_move_to(cr, ox, oy);
      cairo_line_to(cr, tx, ty);
      cairo_stroke(cr);
      show_text(cr, names[k], ox + 17 * v.right_m, oy - 17 * v.up_m + 3, Align::centre);
    }

    cairo_set_line_join(cr, CAIRO_LINE_JOIN_ROUND);
    for (int i = 0; i < n; ++i) {
      const double x0 = i * SL::frame_px;
      if (i > 0) {
        cairo_set_source_rgb(cr, 0.8, 0.8, 0.8);
        cairo_set_line_width(cr, 1);
        cairo_move_to(cr, x0 + 0.5, SL::title_px);
        cairo_line_to(cr, x0 + 0.5, H - (key.empty() ? 0 : SL::key_px));
        cairo_stroke(cr);
      }
      if (frames.empty()) {
        set_font(cr, 13, false, true);
        cairo_set_source_rgb(cr, 0.45, 0.45, 0.45);
        show_text(cr, "no frames", x0 + 0.5 * SL::frame_px,
                  SL::title_px + 0.5 * SL::frame_px + 4, Align::centre);
        continue;
      }
      const auto ui = static_cast<std::size_t>(i);
      cairo_save(cr);
      cairo_rectangle(cr, x0, SL::title_px, SL::frame_px, SL::frame_px);
      cairo_clip(cr);
      const double cx = x0 + 0.5 * SL::frame_px, cy = SL::title_px + 0.5 * SL::frame_px;
      cairo_set_line_width(cr, 1.2);
      for (const Projected& pr : proj[ui]) {
        for (std::size_t k = 0; k < pr.pts.size(); ++k) {
          const double px = cx + (pr.pts[k][0] - rc) * scale;
          const double py = cy - (pr.pts[k][1] - uc) * scale;
          if (k == 0)
            cairo_move_to(cr, px, py);
          else
            cairo_line_to(cr, px, py);
        }
        const Rgb c = palette_colour(pr.colour);
        if (pr.pts.size() >= 3) {
          cairo_close_path(cr);
          set_colour(cr, c, 0.5);
          cairo_fill_preserve(cr);
        }
        set_colour(cr, c);
        cairo_stroke(cr);
      }
      cairo_restore(cr);
      set_font(cr, 12);
      cairo_set_source_rgb(cr, 0, 0, 0);
      show_text(cr, frames[ui].caption, cx, SL::title_px + SL::frame_px + 20, Align::centre);
    }
    draw_strip_key(cr, key, SL::title_px + SL::frame_px + SL::caption_px);
  };
  write_svg_and_png(W, H, draw, stem);
}

}  // namespace orni::app
